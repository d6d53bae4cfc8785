"""4. The stages by hand: plan + blend + retime (reference), sample, compensate, check."""

import trajgen
from trajgen.options import build
from trajgen.stages.check import check_commands
from trajgen.stages.compensate import compensate
from trajgen.stages.reference import reference
from trajgen.stages.sample import sample

PROGRAM = "G21 G90\nG0 X0 Y0 C0\nG1 X8 Y2 C20 F1200\nG1 X2 Y6 C-10\nM2"

machine = trajgen.default_machine()
options = build(period=0.002, compensate="inverse")
ref = reference(PROGRAM, machine, options, compensating=True)
law = ref.law_at(1.3)                         # the retimer's law 1.3 times slower, averaged
whole = sample(ref.path, law, machine, {}, whole=True)
values = compensate(whole, ref.path, law, machine, "inverse", {})
checked = whole.__class__(t=whole.t, values=values, names=whole.names, units=whole.units)
peaks, exceeded = check_commands(checked, machine, law, ref.path,
                                 ref.method.keeps(machine))
print(f"{law.n_samples} samples; exceeded: {[e.text() for e in exceeded] or 'none'}")
