"""The identified airframe configurations (``<name>.yaml``); installed as ``sitl_bridge.aircraft``
so that a non-editable install carries them."""
