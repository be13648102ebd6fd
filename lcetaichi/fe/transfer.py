"""What one launch of Engine.evaluate_kernel does: the mode word of the Engine's host transfers.

Every host transfer of the Engine's fields, and every force pass the host asks for, is a launch
of that one kernel with one float64 array `io`: every kernel costs its Taichi front end and its
loading in each process, a field's from_numpy / to_numpy is a kernel of its own, and each array
argument adds to the Python cost of a launch (benchmarks/kernel_costs.py counts the kernels and
their costs).  The mode word (`transfer_mode`) says what the launch does, in this order:

    CONTROLS     io[:8] -> the 0-D control fields (Engine._write_controls' order)
    PUT          io -> the node field `put` (a NodeField); with REST the velocities are zeroed
    FORCES       the force pass: node_f = -dU/dx and the energies, io[2 N: 2 N + 3] = elastic,
                 nematic, status; then REPORT: the chunk report into io[2 N + 3:] (REPORT_KEYS),
                 or TAKE_FLAGS: the status flags cleared
    GET          the node field `get` -> io
A node field's values sit at io[w i + c] for node i, component c (w its width).
"""

import enum
import functools

from lcetaichi.fe.report import REPORT_KEYS


class NodeField(enum.IntEnum):
    """The node fields a transfer moves to and from numpy."""
    POSITION = 0
    VELOCITY = 1
    FORCE = 2
    CIS = 3
    INV_MASS = 4

    @property
    def width(self) -> int:
        """Entries a node: 2 for a vector field, 1 for a scalar one."""
        return 2 if self <= NodeField.FORCE else 1


class Transfer(enum.IntFlag):
    """The parts of one evaluate launch (see the module's docstring)."""
    PUT = 1
    REST = 2
    REPORT = 4
    TAKE_FLAGS = 8
    GET = 16
    FORCES = 32
    CONTROLS = 64


# where the mode word keeps the codes of the fields put and got (4 bits each)
PUT_SHIFT, GET_SHIFT = 8, 12
FIELD_BITS = 15
# io's entries after the node field: elastic, nematic, status, then the report
OUT_SIZE = 3 + len(REPORT_KEYS)


@functools.lru_cache(maxsize=None)
def transfer_mode(flags: Transfer = Transfer(0), put: NodeField | None = None,
                  get: NodeField | None = None) -> int:
    """The mode word: `flags`, plus the PUT of node field `put` and the GET of `get` where
    given.  (Cached: an IntFlag's `|` costs microseconds, and a run asks for a handful of
    words thousands of times.)"""
    mode = int(flags)
    if put is not None:
        mode |= int(Transfer.PUT) | int(put) << PUT_SHIFT
    if get is not None:
        mode |= int(Transfer.GET) | int(get) << GET_SHIFT
    return mode


@functools.lru_cache(maxsize=None)
def force_pass_mode(rest: bool, report: bool, take_flags: bool, put: bool, get: bool) -> int:
    """The mode word of a force pass (Engine.evaluate_strip): FORCES, plus REST, REPORT and
    TAKE_FLAGS as asked, with the positions put first and the forces got after where asked."""
    flags = (Transfer.FORCES | (Transfer.REST if rest else 0) | (Transfer.REPORT if report else 0)
             | (Transfer.TAKE_FLAGS if take_flags else 0))
    return transfer_mode(Transfer(flags), put=NodeField.POSITION if put else None,
                         get=NodeField.FORCE if get else None)
