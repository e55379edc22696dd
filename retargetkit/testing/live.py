"""The live-source contract: frames fed in come out, in order, with the source's statistics."""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from retargetkit.kinematics.motion import Motion
from retargetkit.testing.contract import ContractReport, demo_motion


def check_live_source(make_source: Callable[[], Any], feed: Callable[[Any, Motion], None], *,
                      clip: Motion | None = None, n_frames: int = 20, timeout: float = 5.0,
                      strict: bool = True) -> ContractReport:
    """The LiveSource contract: ``make_source()`` builds the source (adapted by
    :func:`~retargetkit.source.as_live` if it only implements ``frames()``); ``feed(source, motion)``
    sends ``motion``'s frames to it the way the device would (for mocopi: UDP datagrams to
    its address). Then: the skeleton comes (with the roles the retargeters need); :meth:`drain`
    gives every fed frame once, in order, as 1-frame motions on that skeleton, without waiting;
    :meth:`latest` is the newest and is not consumed; :meth:`stats` is a mapping of counts;
    :meth:`close` is idempotent and ends :meth:`frames`."""
    from retargetkit.source import LiveSource, as_live
    from retargetkit.retargeting.targets import REQUIRED_ROLES

    motion = (clip if clip is not None else demo_motion()).slice(0, n_frames)
    report = ContractReport("live source")
    state: dict[str, Any] = {}

    def build() -> str:
        src = make_source()
        state["raw"] = src
        state["src"] = as_live(src)
        report.subject = f"live source {state['src'].describe()}"
        return "" if isinstance(src, LiveSource) else f"{type(src).__name__} is not a LiveSource: adapted by as_live"

    if not report.run("builds", build):
        return report.raise_for_failures() if strict else report
    src = state["src"]

    def skeleton() -> str:
        feed(state["raw"], motion.slice(0, 1))
        sk = src.wait_for_skeleton(timeout)
        missing = [r for r in REQUIRED_ROLES if not sk.has_role(r)]
        assert not missing, f"the skeleton lacks roles {missing}"
        state["sk"] = sk
        return f"{sk.n_joints} joints, profile {sk.profile}"

    def drain() -> str:
        import time

        t_end = time.monotonic() + timeout
        got = list(src.drain())
        feed(state["raw"], motion)
        while time.monotonic() < t_end:
            got += src.drain()
            if len(got) >= motion.n_frames:
                break
            time.sleep(0.01)
        fresh = got[-motion.n_frames:]
        assert len(fresh) >= motion.n_frames, f"{len(got)} frames drained, {motion.n_frames} fed"
        seqs = [f.seq for f in got]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), "drain() frames out of order or repeated"
        for f in fresh:
            assert f.motion.n_frames == 1, "a SourceFrame holds one frame"
            assert f.motion.skeleton.n_joints == state["sk"].n_joints, "frames are not on the announced skeleton"
            assert np.all(np.isfinite(f.motion.rotations)), "non-finite rotations"
        t0 = time.perf_counter()
        again = src.drain()
        took = time.perf_counter() - t0
        assert again == [], "drain() twice gave frames twice"
        assert took < 0.05, f"drain() waited {took * 1000:.0f} ms"
        last = src.latest()
        assert last is not None and last.seq == got[-1].seq, "latest() is not the newest frame"
        assert src.latest() is last, "latest() consumed the frame"
        return f"{len(got)} frames in order"

    def stats() -> str:
        st = src.stats()
        assert isinstance(st, Mapping) and all(isinstance(v, int) for v in st.values()), f"stats() gave {st!r}"
        return ", ".join(f"{k} {v}" for k, v in st.items())

    def close() -> str:
        import threading

        src.close()
        src.close()
        done = threading.Event()
        threading.Thread(target=lambda: (list(src.frames()), done.set()), daemon=True).start()
        assert done.wait(timeout), "frames() does not end after close()"
        return ""

    ok = report.run("the skeleton arrives, with the retargeters' roles", skeleton)
    if ok:
        report.run("drain() / latest(): every frame once, in order, without waiting", drain)
    report.run("stats() counts", stats)
    report.run("close() is idempotent and ends frames()", close)
    return report.raise_for_failures() if strict else report
