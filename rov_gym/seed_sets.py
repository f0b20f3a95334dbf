"""The published seed sets of the randomised scenarios: one block of :data:`SEED_BLOCK` seeds per task.

A task's training, validation and test seeds lie in its own block (``field``: block 0, seeds 0 .. 300,199), so
no seed of one task's sets is in another task's: a policy trained on one task never met another task's test
episodes, and two tasks' test sets are not the same draws of plant and initial pose (tested over every
registered scenario). Blocks: ``field`` 0, the reference suite :data:`SUITE_FIRST_BLOCK` onwards, the ocean
tiers :data:`TIER_FIRST_BLOCK` onwards.
"""

from __future__ import annotations

#: Seeds per task block.
SEED_BLOCK = 1_000_000
#: The first block of the reference suite's tasks (one per family, then the mixture).
SUITE_FIRST_BLOCK = 1
#: The first block of the ocean tiers (room for ten suite tasks before it).
TIER_FIRST_BLOCK = 11
#: Offsets of the validation and test seeds inside a block.
VALIDATION_OFFSET, TEST_OFFSET = 100_000, 300_000


def seed_block(block: int, n_train: int, n_validation: int, n_test: int) -> dict[str, tuple[int, ...]]:
    """``train_seeds``, ``validation_seeds`` and ``test_seeds`` of task block ``block`` (Scenario fields)."""
    base = SEED_BLOCK * block
    return {"train_seeds": tuple(range(base, base + n_train)),
            "validation_seeds": tuple(range(base + VALIDATION_OFFSET, base + VALIDATION_OFFSET + n_validation)),
            "test_seeds": tuple(range(base + TEST_OFFSET, base + TEST_OFFSET + n_test))}
