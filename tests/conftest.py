"""The suite uses the project's own pytest plugin (sitl_run, loaded from the package's pytest11
entry point) and pytest's pytester to check the plugin from the outside."""

pytest_plugins = ("pytester",)
