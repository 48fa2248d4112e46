"""``python -m sitl_bridge.identify``: the in-process identification of the F-16."""

from sitl_bridge.identify.flights import main

if __name__ == "__main__":
    main()
