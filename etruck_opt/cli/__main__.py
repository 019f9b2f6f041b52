"""`python -m etruck_opt.cli …`, the same as `etruck …`."""
from .main import main

if __name__ == "__main__":
    raise SystemExit(main())
