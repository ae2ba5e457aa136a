"""Present positions during a recording, in the file's units, with failed reads counted."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drivers.errors import CommunicationError, PortLost, ServoError
from trajgen.config import Plan

__all__ = ["PositionReader", "RecordingEnded"]


class RecordingEnded(Exception):
    """The recording cannot go on (the bus stopped answering, the raw file cannot be written):
    it ends with what it has captured.

    Attributes
    ----------
    lost : bool
        The port itself went away (nothing more can be sent).
    """

    def __init__(self, message: str, lost: bool = False) -> None:
        super().__init__(message)
        self.lost = lost


class PositionReader:
    """One sync read of every joint per call; a failed read is left for the next call.

    Parameters
    ----------
    bus : DynamixelBus
        Opened with the joints' calibration.
    plan : Plan
        The joints (their ids, in order) and units.
    max_failures : int
        Failed reads in a row that end the recording.

    Attributes
    ----------
    failures : int
        Failed reads so far.
    """

    def __init__(self, bus, plan: Plan, max_failures: int) -> None:
        self.bus, self.max_failures = bus, max_failures
        self.ids = [j.id for j in plan.joints]
        self.names = {j.id: j.name for j in plan.joints}
        self.scale = 1.0 / plan.radians_per_unit
        self.failures = 0
        self._in_a_row = 0

    def read(self) -> NDArray[np.float64] | None:
        """Present positions in file units, or None after a failed read.

        Raises
        ------
        RecordingEnded
            After ``max_failures`` failed reads in a row, a hardware error, or a lost port.
        """
        try:
            found = self.bus.read_positions(self.ids)
        except PortLost as exc:
            raise RecordingEnded(str(exc), lost=True) from None
        except ServoError as exc:
            raise RecordingEnded(self._named(exc)) from None
        except CommunicationError as exc:
            self.failures += 1
            self._in_a_row += 1
            if self._in_a_row >= self.max_failures:
                raise RecordingEnded(
                    f"{self._named(exc)}; {self._in_a_row} reads in a row failed"
                ) from None
            return None
        self._in_a_row = 0
        return np.array([found[i] for i in self.ids]) * self.scale

    def _named(self, exc: Exception) -> str:
        """The bus's message with the joint's name beside the servo's id."""
        servo_id = getattr(exc, "servo_id", None)
        if servo_id not in self.names:
            return str(exc)
        return str(exc).replace(
            f"servo {servo_id}:", f"servo {servo_id} (joint '{self.names[servo_id]}'):", 1
        )
