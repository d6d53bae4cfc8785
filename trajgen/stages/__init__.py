"""The stages of :func:`trajgen.convert`, one module each, in the order they run::

    plan      program text/file -> Program -> Path (checked: axes, stroke of the ends, length)
    blend     Path -> Path (corners blended within the tolerance, for a method that blends)
    timing    Path -> TimeLaw (the retime method on the timing limits; then, when
              compensating, the law averaged for the pre-warp and stretched by the headroom)
    sample    TimeLaw -> Trajectory / TrajectoryStream (machine axes at the servo period)
    compensate  Trajectory -> axis values (the pre-warp strategy, or a learning step)
    headroom  the bounded loop around timing.stretch + sample + compensate that reserves the
              room a correction needs within the limits the method keeps
    check     commands -> every exceeded limit (every axis's v, a, j at the servo period, by
              differences) and the stroke
    (write)   :meth:`trajgen.pipeline.ConvertResult.write` -> :mod:`trajgen.io`

Each stage is a function with typed inputs and outputs; :mod:`trajgen.pipeline` calls them in
turn. Nothing here imports the pipeline or :mod:`trajgen.simulate`.
"""
