"""Orchestration: one log analysed from open to prediction (`analyse`), gain sweeps (`sweep`),
field runs side by side (`compare`), synthetic field runs (`simulate`), trackan's own files
(`files`) and an ArduPilot rover log's wheel-rate gains (`ardupilot_log`). Nothing here draws a
page or schedules a campaign."""
