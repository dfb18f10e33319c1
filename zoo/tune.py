"""``python -m zoo.tune`` from the repository: runs :mod:`sb3_rmaddpg.zoo.tune`."""

from sb3_rmaddpg.zoo.tune import main

if __name__ == "__main__":
    main()
