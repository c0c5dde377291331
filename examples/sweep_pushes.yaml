# Push sizes on MuJoCo (`wbqp sim`): a 0.1 s side push on the pelvis at 1 s while Talos
# stretches its arms, closed loop; `options.` grid keys set an option per point.
#   wbqp sweep examples/sweep_pushes.yaml --out pushes.parquet --plots out
task: ../tasks/stretch_arms.yaml
mode: sim
solver: qp
grid:
  options.push: ["0,100@1.0:0.1", "0,200@1.0:0.1", "0,300@1.0:0.1", "0,350@1.0:0.1",
                 "0,400@1.0:0.1", "0,500@1.0:0.1", "0,600@1.0:0.1"]
