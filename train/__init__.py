"""Training of learned controllers: SB3 learners on the native batched residual environment."""

#: The learners ``python -m train`` and ``python -m train.sweep`` accept (``train.algos.ALGORITHMS`` maps each to its
#: class; this tuple lets the command lines parse without importing torch).
ALGORITHM_NAMES = ("ppo", "sac", "td3", "tqc")
