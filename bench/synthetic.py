"""``python -m bench.synthetic``: devkit/synthetic.py's command line (a study of synthetic results)."""

from devkit.synthetic import main

if __name__ == "__main__":
    main()
