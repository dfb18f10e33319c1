"""``python -m zoo.enjoy`` from the repository: runs :mod:`sb3_rmaddpg.zoo.enjoy`."""

from sb3_rmaddpg.zoo.enjoy import main

if __name__ == "__main__":
    main()
