# HIL smoke test: 5 sim-min of the paper scenario, paced at 30x (2 s wall per
# control period), for a run with a pump stand-in in the loop, which runs
# at the same 30x (a real pump runs at 1x: pump.device_time_scale 1):
#   pump_standin --link /tmp/pump0 --time-scale 30 &
#   fluid-ros launch --scenario hil-smoke --controllers rhc --pump serial --port /tmp/pump0
/**:
  ros__parameters:
    scenario:
      name: hil-smoke  # [-] scenario label; -
      duration_min: 5.0  # [min] session length; Grant & Mirinejad, Sec. III (60 min)
    pump:
      device_time_scale: 30.0  # [-] serial: the device's minutes per wall minute (1: a real pump; a stand-in's --time-scale); paced, graph.real_time_factor must equal it; a real pump runs on wall time
    graph:
      mode: paced  # [-] lockstep: patient waits for each delivery (deterministic); paced: real-time factor; msg_docs/architecture.md
      real_time_factor: 30.0  # [-] paced mode: sim seconds per wall second; assumed
