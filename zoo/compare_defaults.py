"""``python -m zoo.compare_defaults`` from the repository: runs :mod:`sb3_rmaddpg.zoo.compare_defaults`."""

from sb3_rmaddpg.zoo.compare_defaults import main

if __name__ == "__main__":
    main()
