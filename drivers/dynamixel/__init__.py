"""Dynamixel backend: :class:`DynamixelBus` on dynamixel-sdk, the any-rate ``search`` and the
one-rate ``scan`` helper."""

from drivers.dynamixel.backend import DynamixelBus
from drivers.dynamixel.scan import ScanResult, scan
from drivers.dynamixel.search import Found, SearchReport, search

__all__ = ["DynamixelBus", "Found", "ScanResult", "SearchReport", "scan", "search"]
