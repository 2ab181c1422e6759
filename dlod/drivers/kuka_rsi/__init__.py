"""KUKA robot over RSI-style Ethernet XML: XML codec and the UDP endpoint."""
