"""Dynamixel XM430-W350 support: control table, driver bus I/O (dynamixel_sdk), Protocol 2.0 emulator."""
