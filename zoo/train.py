"""``python -m zoo.train`` from the repository: runs :mod:`sb3_rmaddpg.zoo.train`."""

from sb3_rmaddpg.zoo.train import main

if __name__ == "__main__":
    main()
