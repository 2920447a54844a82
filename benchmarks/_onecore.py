"""One pinned core per engine, and LAMMPS's own timing of its loop.

Each engine runs on one core: a program under `taskset` (`pinned`), or this process with every
thread it has and will start (`pin_this_process`; XLA's CPU client starts worker threads on
every core it may use, so an unpinned "one core" run uses both). LAMMPS is timed by the "Loop
time" it prints for its `run`, which leaves out its setup and the mpiexec start-up.
"""

import os
import re
import shutil

CORE = min(os.sched_getaffinity(0))
_LOOP = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps", re.M)
_SECTION = re.compile(r"^(Pair|Bond|Kspace|Neigh|Comm|Output|Modify|Other)\s*\|\s*\S+\s*\|\s*(\S+)\s*\|", re.M)


def pinned(cmd):
    """`cmd` (argv) run on one core."""
    if shutil.which("taskset") is None:
        raise SystemExit("taskset (util-linux) is needed to pin each engine to one core")
    return ["taskset", "-c", str(CORE), *cmd]


def pin_this_process():
    """Pin every thread of this process (XLA's CPU client may have started its workers already)
    and every thread it starts from now on to `CORE`."""
    for tid in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(tid), {CORE})


def lammps_loop(log_text):
    """(loop seconds, steps, {section: avg seconds}) of the last `run` in a LAMMPS log."""
    loops = _LOOP.findall(log_text)
    if not loops:
        raise RuntimeError("no 'Loop time' in the LAMMPS log")
    seconds, _, steps = loops[-1]
    tail = log_text[log_text.rindex("Loop time of"):]
    return float(seconds), int(steps), {k: float(v) for k, v in _SECTION.findall(tail)}


def timed(fn):
    """(wall seconds, CPU seconds of this process) of fn(); CPU time is robust to a busy machine."""
    import time

    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def settled_run(sim, steps, warm_steps):
    """(wall s, CPU s, steps per rebuild) of `steps` steps of a `Simulation`, after runs of
    `warm_steps` until one compiles nothing (the list has its size); a reallocation inside the
    timed run, whose compile is then in its time, is said."""
    compiled = -1
    while compiled != len(sim._compiled):
        compiled = len(sim._compiled)
        sim.run(warm_steps, thermo_every=warm_steps)
    rebuilds = sim.rebuilds
    wall, cpu = timed(lambda: sim.run(steps, thermo_every=steps))
    if len(sim._compiled) != compiled:
        print("  (the list was reallocated inside the timed run: a compile is in its time)", flush=True)
    return wall, cpu, steps / max(sim.rebuilds - rebuilds, 1)


def step_parts(sim, reps=20):
    """CPU ms of one list rebuild, one pair-force pass, one bonded pass (forces by autodiff and
    the virial) and one whole step on a fixed list (forces, integration, body, thermo) at the
    current state of a `Simulation` ("cells" policy), each the least of three timings of `reps`
    calls inside one compiled loop (as in a run, without per-call dispatch); "rest" is the step
    on a fixed list less its pair and bonded passes."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from jaxcilia.dpd import _observables, _pairlist
    from jaxcilia.dpd._integrator import dpd
    from jaxcilia.dpd._bonded import term_virial
    from jaxcilia.dpd._rng import step_key

    st, system, grid, cap = sim.state, sim.system, sim._grid, sim._cap
    table, box = system.table.astype(system.dtype), jnp.asarray(system.box, system.dtype)
    disp, _ = system.space()

    def rebuild(k, R):  # every output used, so nothing of the build is dead code
        nl = _pairlist.build(grid, cap, R + 1e-9 * k)
        return jnp.sum(nl.i + nl.j, dtype=jnp.int32) + jnp.sum(nl.inv, dtype=jnp.int32)

    def pair(k, R):  # inputs vary with k, so nothing is hoisted out of the loop
        p = _pairlist.pair_forces(table, box, R + 1e-12 * k, st.velocity, system.species, sim._neighbors,
                                  step_key(st.seed, st.step + k), system.dt)
        return jnp.sum(p.force) + p.virial + p.energy + jnp.sum(p.stress)

    def bonded(k, R):
        R = R + 1e-12 * k
        e, g = jax.value_and_grad(lambda R: sum((t(R, disp) for t in system.bonded), jnp.zeros((), R.dtype)))(R)
        return e + jnp.sum(g) + sum(jnp.sum(term_virial(t, R, disp)) for t in system.bonded)

    _, apply = dpd(system)

    def step(k, R):
        s = apply(eqx.tree_at(lambda s: s.position, st, R + 1e-12 * k), sim._neighbors)
        return sum(_observables.thermo(system, s).values()) + jnp.sum(s.position)

    out = {}
    for name, fn in (("rebuild", rebuild), ("pair", pair), ("bonded", bonded), ("step", step)):
        if name == "bonded" and not system.bonded:
            continue
        loop = jax.jit(lambda R, fn=fn: jax.lax.fori_loop(
            0, reps, lambda k, acc: acc + fn(k, R).astype(jnp.float64), jnp.zeros((), jnp.float64)))
        jax.block_until_ready(loop(st.position))
        out[name] = 1e3 * min(timed(lambda: jax.block_until_ready(loop(st.position)))[1] for _ in range(3)) / reps
    out["rest"] = out.pop("step") - out["pair"] - out.get("bonded", 0.0)
    return out
