"""The serial ports of this computer, and the USB adapters for Dynamixel buses among them.

Ports come from pyserial's ``serial.tools.list_ports.comports()``. Adapters are known by USB
vendor and product id, or by the product name they report:

- ROBOTIS U2D2: FTDI FT232H, 0403:6014;
- ROBOTIS OpenRB-150: 2F5D:2202 (``boards.txt`` of ROBOTIS-GIT/OpenRB-150);
- ROBOTIS OpenCM9.04 and OpenCR: by the product name they report;
- USB2Dynamixel and other FTDI FT232R adapters: 0403:6001;
- CH340 (1A86:7523) and Silicon Labs CP210x (10C4:EA60) USB-serial adapters.

FTDI adapters hold received bytes up to their latency timer (16 ms by default on Linux): the
Linux usb-serial driver shows it in sysfs, where writing 1 speeds up every reply.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from drivers.dynamixel.port import USB_SERIAL_SYSFS, latency_timer_path

__all__ = ["SerialPort", "describe_ports", "latency_fix", "list_ports"]

FTDI = 0x0403
_BY_USB_ID = {
    (FTDI, 0x6014): "ROBOTIS U2D2 (FTDI FT232H)",
    (0x2F5D, 0x2202): "ROBOTIS OpenRB-150",
    (FTDI, 0x6001): "FTDI FT232R (USB2Dynamixel and others)",
    (0x1A86, 0x7523): "CH340 USB-serial",
    (0x10C4, 0xEA60): "Silicon Labs CP210x USB-serial",
}
_BY_PRODUCT = (("OpenCM", "ROBOTIS OpenCM"), ("OpenCR", "ROBOTIS OpenCR"), ("U2D2", "ROBOTIS U2D2"))


@dataclass(frozen=True)
class SerialPort:
    """One serial port.

    Attributes
    ----------
    device : str
        Its path (``/dev/ttyUSB0``, ``COM3``).
    description : str
        What the system calls it.
    vid, pid : int or None
        USB vendor and product id (None for a port that is not on USB).
    serial_number : str or None
        The adapter's USB serial number, which tells two alike adapters apart.
    adapter : str or None
        The Dynamixel adapter it is known as, or None.
    latency_ms : float or None
        The FTDI latency timer, read from sysfs (None where there is none to read).
    latency_path : str or None
        The sysfs file of that timer.
    """

    device: str
    description: str
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    adapter: str | None = None
    latency_ms: float | None = None
    latency_path: str | None = None

    @property
    def usb_id(self) -> str:
        """``VID:PID`` in hex, or ``-`` for a port that is not on USB."""
        return "-" if self.vid is None else f"{self.vid:04X}:{self.pid or 0:04X}"


def _adapter(vid: int | None, pid: int | None, names: str) -> str | None:
    known = _BY_USB_ID.get((vid, pid))
    if known is not None:
        return known
    return next((adapter for word, adapter in _BY_PRODUCT if word.lower() in names.lower()), None)


def describe_ports(comports: Iterable, sysfs: str | None = None) -> list[SerialPort]:
    """Describe the ports ``comports()`` listed (pyserial ``ListPortInfo``), sorted by device.

    Parameters
    ----------
    comports : iterable of serial.tools.list_ports_common.ListPortInfo
        What ``serial.tools.list_ports.comports()`` returned.
    sysfs : str, optional
        Where the usb-serial devices' directories are, for reading FTDI latency timers
        (default ``USB_SERIAL_SYSFS``).
    """
    sysfs = USB_SERIAL_SYSFS if sysfs is None else sysfs
    ports = []
    for info in comports:
        names = " ".join(filter(None, (info.description, info.product, info.manufacturer)))
        path = latency_timer_path(info.device, sysfs) if info.vid == FTDI else None
        latency = None
        if path is not None:
            try:
                with open(path) as f:
                    latency = float(f.read().strip())
            except (OSError, ValueError):
                latency = None
        ports.append(
            SerialPort(
                info.device,
                info.description or "",
                info.vid,
                info.pid,
                info.serial_number,
                _adapter(info.vid, info.pid, names),
                latency,
                path,
            )  # fmt: skip
        )
    return sorted(ports, key=lambda port: port.device)


def list_ports() -> list[SerialPort]:
    """The serial ports this computer has now (see :func:`describe_ports`)."""
    from serial.tools import list_ports as pyserial_ports

    return describe_ports(pyserial_ports.comports())


def latency_fix(port: SerialPort) -> str | None:
    """The command that sets ``port``'s latency timer to 1 ms, when it is above that."""
    if port.latency_ms is None or port.latency_ms <= 1 or port.latency_path is None:
        return None
    return f"echo 1 | sudo tee {port.latency_path}"
