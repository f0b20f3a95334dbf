"""``python -m train.zoo ALGO``: print the path of the shipped rl_zoo3 hyper-parameter file of ALGO."""

from __future__ import annotations

import argparse

from train.zoo import ALGOS, config_file


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m train.zoo", description=__doc__)
    parser.add_argument("algo", choices=ALGOS, help="algorithm of the hyper-parameter file")
    print(config_file(parser.parse_args(argv).algo))


if __name__ == "__main__":
    main()
