"""`python -m stemmark_train ...`: see train.py."""

from .train import main

main()
