"""Write a synthetic ArduPilot Rover skid-steer log that ran the wheel-rate controller
(deterministic): the L path on sandy loam, ``ardupilot-wrc`` with the gains below on a 14.8 V
(4S) battery, logged the way the rover logs it (trackan's ardupilot-rover writers: PARM /
PARAM_VALUE with the WRC_* gains, WENC, RCOU, BAT, THR, STER, GPS, and the wheel-rate terms
as DataFlash PIDW / tlog PID_TUNING axes 7 and 8).

    python tools/make_rover_sample.py [OUT_DIR]     # rover_L_sandy_loam_wrc.bin and .tlog
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trackan.analysis.simulate import sample_follower, simulate_field_run
from trackan.control.ardupilot_log import wheel_pid_of
from trackan.control.ardupilot_wrc import ArduPilotWRCGains, to_params
from trackan.io.write import RoverOutputs, write_run

BATTERY_V = 14.8
#: what the rover flew: a soft, slow tune (FF close to the drive's n, little P and I)
FLOWN = ArduPilotWRCGains(WRC_RATE_FF=6.0, WRC_RATE_P=1.0, WRC_RATE_I=4.0, WRC_RATE_IMAX=20.0,
                          WRC_RATE_D=0.0, WRC_RATE_FLTE=10.0, WRC_RATE_FLTD=0.0,
                          WRC_RATE_MAX=12.0, battery_v=BATTERY_V)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", default=Path("rover_sample"), type=Path)
    args = ap.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    run = simulate_field_run("L", "sandy-loam", "ardupilot-wrc", gains=FLOWN, seed=10,
                             follower=sample_follower("L"), u_max=BATTERY_V)
    rover = RoverOutputs(battery_v=BATTERY_V, extra_params=tuple(to_params(FLOWN).items()),
                         wheel_pid=wheel_pid_of(run, FLOWN))
    for fmt in ("bin", "tlog"):
        print(write_run(run, args.out_dir / f"rover_L_sandy_loam_wrc.{fmt}", fmt,
                        preset="ardupilot-rover", rover=rover))


if __name__ == "__main__":
    main()
