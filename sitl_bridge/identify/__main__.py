"""``python -m sitl_bridge.identify``: the in-process identification of the F-16 (the options of
``sitl-bridge identify f16``)."""

from sitl_bridge.cli.identify import flights_main

if __name__ == "__main__":
    flights_main()
