"""``python -m avtflock.cli``: the ``avtflock`` console script."""

from avtflock.cli import main

if __name__ == "__main__":
    main()
