"""Physics runs on MuJoCo (`wbqp sim`): the model (wbqp.sim.model), stepping and sensing
(wbqp.sim.physics), the closed and open loops (wbqp.sim.loop), the record and its files
(wbqp.sim.record). See docs/physics.md."""

DEFAULT_TIMESTEP_S = 0.0002  # physics step [s]: 5 kHz (docs/physics.md says why)
