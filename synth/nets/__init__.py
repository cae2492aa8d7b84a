"""The networks synth trains and reads: its policy and router nets (:mod:`synth.nets.policy`), the
student artifact that stores a router and its units (:mod:`synth.nets.student`), and the forwards of
an SB3 teacher's policy (:mod:`synth.nets.sb3`)."""
