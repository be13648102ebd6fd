"""What a run shows on stderr while it goes: a notice while the kernels compile, the stage in
progress (what it is, its simulated time against its end, percent done, an ETA) and a line
when the strip snaps.

On a terminal each stage is a tqdm bar updated in place; when stderr is not a terminal (piped
to a file or a log), plain lines: one when a stage starts, then one every PLAIN_EVERY_S seconds
of wall time or every PLAIN_STEP of the stage, whichever comes first.

`Progress` is driven by the run's per-chunk callback (`runner.LiveOutput`): `stage_start`
once per stage (from `stages.StageLoop`), `chunk` after each chunk's trajectory sample.
It only reads what the chunk loop has already computed (the clock, the recorder's newest
mid-span sample), so it adds no engine work.  Batches and sweeps have their own bars and no
`Progress`.
"""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

from lcetaichi.fe.measure import classify_state
from lcetaichi.scene.model import first_lit_stage

# Plain (piped) output: a line at least every this many wall seconds, and at every tenth.
PLAIN_EVERY_S = 5.0
PLAIN_STEP = 0.1
# A terminal bar is redrawn at most this often (the chunk loop may run thousands of chunks/s).
TTY_EVERY_S = 0.25


def _t(seconds: float) -> str:
    return f"{seconds:.4g} s"


def _um(metres: float) -> str:
    return f"{metres * 1e6:.4g} µm"


def stage_label(stages, k: int) -> str:
    """What stage k does, in words: "dark relax", "aperture 300 µm at 45 mW/cm²", "light off",
    "prescribed cis 0.05 (bottom) to 0 (top)"."""
    st = stages[k]
    if st.cis_fraction is not None:
        cis = st.cis_fraction
        if isinstance(cis, tuple):
            return f"prescribed cis {cis[0]:g} (bottom) to {cis[1]:g} (top)"
        return f"prescribed cis {cis:g}"
    if not st.lit:
        first = first_lit_stage(stages)
        return "light off" if first is not None and first < k else "dark relax"
    power = f"{st.intensity / 10.0:.4g} mW/cm²"  # W/m^2 -> mW/cm^2
    if st.mask == "uniform":
        return f"uniform light at {power}"
    if st.mask == "intervals":
        spans = ", ".join(f"{a * 1e6:.4g}-{b * 1e6:.4g}" for a, b in st.intervals or ())
        return f"light on [{spans}] µm at {power}"
    width = _um(st.width) if st.width is not None else "?"
    if st.start_width is not None:
        width = f"{st.start_width * 1e6:.4g} → {width}"
    name = {"material": "material-frame aperture"}.get(st.mask, st.mask)
    return f"{name} {width} at {power}"


def _stage_of(k: int, n: int) -> str:
    """'stage 1 of 0-2': numbered as the scene's keys are (stages.1, --set stages.1.KEY), from 0."""
    return f"stage {k} of 0-{n - 1}" if n > 1 else f"stage {k}"


class Progress:
    """The terminal face of one run (see the module docstring).  `file`: where to write
    (default stderr); `tty`: bars (True) or plain lines (False), default: whether `file` is a
    terminal; `clock`: wall clock (seconds)."""

    def __init__(self, scene, file=None, tty: bool | None = None, clock=time.perf_counter):
        self.scene, self.clock = scene, clock
        self.file = sys.stderr if file is None else file
        isatty = getattr(self.file, "isatty", None)
        self.tty = bool(isatty and isatty()) if tty is None else bool(tty)
        self.stage = None  # (k, t0_s, end_s) of the stage in progress
        self.bar = None
        self._wall0 = self._rate_t = None  # wall clock and sim time of the stage's first chunk
        self._last_wall = None
        self._last_step = -1
        self._seen = None  # trajectory samples already looked at for a snap
        self._side = None  # last buckled state: "up" or "down"
        self._last_sign = None  # (time, deflection) of the last sample off the clamp line
        self._crossed = None  # time of the last crossing of the clamp line
        self.snaps: list[tuple[str, str, float]] = []
        self.off = False  # set when the display could not be written

    # ---- lines ----------------------------------------------------------------------------
    def note(self, text: str) -> None:
        """One line (above the bar on a terminal)."""
        if self.bar is not None:
            self._guard(self.bar.write, text, file=self.file)
        else:
            self._print(text)

    def _print(self, text: str) -> None:
        self._guard(print, text, file=self.file, flush=True)

    def _guard(self, write, *args, **kwargs) -> None:
        """A display that cannot be written (stderr closed, a pipe into `head`) is switched
        off: it must not stop the run."""
        if self.off:
            return
        try:
            write(*args, **kwargs)
        except (OSError, ValueError):
            self.off = True

    def compiling(self) -> None:
        self.note(f"{self.scene.name}: compiling kernels (slow on a cold cache only) ...")

    # ---- the stage clock --------------------------------------------------------------------
    def stage_start(self, sim, k: int, t0_s: float, end_s: float) -> None:
        if self.stage is not None and self.scene.stages[self.stage[0]].duration is None:
            # an "until steady" stage is done: it met its steady test, or its cap
            prev = self.stage[0]
            end = "steady" if self._fraction(sim.time) < 0.999 else "not steady at its cap"
            done = (f"{_stage_of(prev, len(self.scene.stages))} "
                    f"{stage_label(self.scene.stages, prev)}: {end} at t = {_t(sim.time)}")
            if self.bar is not None:
                self.bar.set_description_str(done, refresh=False)
                self.bar.total = max(self.bar.n, 1e-300)
                self._guard(self.bar.refresh)
            elif not self.tty:
                self._print(done)
        self._close_bar()
        self.stage = (k, t0_s, end_s)
        self._wall0, self._rate_t, self._last_wall, self._last_step = None, None, None, -1
        if self.off:
            return
        if self.tty:
            self.bar = tqdm(total=max(end_s - t0_s, 1e-300), desc=self._head(sim.time),
                            file=self.file, leave=True, dynamic_ncols=True,
                            bar_format="{desc} |{bar}| {percentage:3.0f}%, ETA {remaining}")
            self._set_bar(sim.time)
        else:
            self._plain(sim.time, force=True)

    def _head(self, t: float) -> str:
        k, _, end = self.stage
        stages = self.scene.stages
        head = f"{_stage_of(k, len(stages))} {stage_label(stages, k)}: t = {_t(t)}"
        if stages[k].duration is None:
            return f"{head}, until steady (at most {_t(end)})"
        return f"{head} of {_t(end)}"

    def _fraction(self, t: float) -> float:
        _, t0, end = self.stage
        return min(1.0, max(0.0, (t - t0) / (end - t0))) if end > t0 else 1.0

    def _eta(self, t: float, now: float) -> float | None:
        if self._wall0 is None or t <= self._rate_t or now <= self._wall0:
            return None
        rate = (t - self._rate_t) / (now - self._wall0)  # simulated s per wall s
        return max(0.0, (self.stage[2] - t) / rate)

    def _set_bar(self, t: float) -> None:
        self.bar.set_description_str(self._head(t), refresh=False)
        self.bar.n = min(self.bar.total, max(0.0, t - self.stage[1]))
        self._guard(self.bar.refresh)

    def _plain(self, t: float, force: bool = False) -> None:
        now = self.clock()
        frac = self._fraction(t)
        step = int(frac / PLAIN_STEP + 1e-9)
        due = self._last_wall is None or now - self._last_wall >= PLAIN_EVERY_S
        if not (force or due or step > self._last_step):
            return
        eta = self._eta(t, now)
        bound = "≤ " if self.scene.stages[self.stage[0]].duration is None else ""
        tail = f", ETA {bound}{tqdm.format_interval(eta)}" if eta is not None else ""
        self._print(f"{self._head(t)}, {100 * frac:.0f} %{tail}")
        self._last_wall, self._last_step = now, step

    # ---- after each chunk -----------------------------------------------------------------
    def chunk(self, sim, recorder) -> None:
        if self.off:
            return
        if self.stage is not None:
            t = sim.time
            if self._wall0 is None:  # the rate is measured from the stage's first chunk on
                self._wall0, self._rate_t = self.clock(), t
            if self.bar is not None:
                now = self.clock()
                if self._last_wall is None or now - self._last_wall >= TTY_EVERY_S:
                    self._last_wall = now
                    self._set_bar(t)
            else:
                self._plain(t)
        self._watch_snap(sim, recorder)

    def _watch_snap(self, sim, recorder) -> None:
        """A line when the mid-span passes from one buckled state to the other."""
        tr, h = recorder.traj, sim.mesh.thickness
        if self._seen is None:  # the samples before this chunk (a resumed run's too) are history
            for i in range(len(tr.time) - 1):
                self._sample(tr.time[i], tr.mid_y[i] - 0.5 * h, h, None)
            self._seen = max(0, len(tr.time) - 1)
        for i in range(self._seen, len(tr.time)):
            self._sample(tr.time[i], tr.mid_y[i] - 0.5 * h, h, recorder)
        self._seen = len(tr.time)

    def _sample(self, t: float, d: float, h: float, recorder) -> None:
        if d != 0.0:
            if self._last_sign is not None and (d > 0) != (self._last_sign[1] > 0):
                t1, d1 = self._last_sign  # linear interpolation, as measure.first_crossing
                self._crossed = t1 + (t - t1) * d1 / (d1 - d)
            self._last_sign = (t, d)
        state = classify_state(d, h)
        if state == "flat":
            return
        if self._side is not None and state != self._side and recorder is not None:
            t_snap = self._crossed if self._crossed is not None else t
            self.snaps.append((self._side, state, t_snap))
            light_on = self._light_on(recorder)
            after = (f" ({t_snap - light_on:.4g} s after light on)"
                     if light_on is not None and t_snap >= light_on else "")
            self.note(f"{self.scene.name}: snapped {self._side} → {state} at t = {_t(t_snap)}{after}")
        self._side = state

    def _light_on(self, recorder) -> float | None:
        """When the first lit (or prescribed-cis) stage started: the end of the stage before,
        as `runner.summarize` times it; None when no stage has light."""
        stages = self.scene.stages
        first = first_lit_stage(stages)
        if first is None:
            return None
        if first == 0:
            return 0.0
        tr = recorder.traj
        i = next((i for i, s in enumerate(tr.stage) if s >= first), None)
        return float(tr.time[i - 1]) if i else None

    # ---- the end --------------------------------------------------------------------------
    def _close_bar(self) -> None:
        if self.bar is not None:
            bar, self.bar = self.bar, None
            self._guard(bar.close)

    def close(self, sim=None) -> None:
        """The run has ended (any status): draw the bar's last state and leave it."""
        if self.bar is not None and sim is not None and self.stage is not None and not self.off:
            self._set_bar(sim.time)
        self._close_bar()
