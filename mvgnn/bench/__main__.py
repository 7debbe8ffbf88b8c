"""``python -m mvgnn.bench``: the ``mvgnn-bench`` console script."""

from mvgnn.bench import main

if __name__ == "__main__":
    main()
