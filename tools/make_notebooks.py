"""Write the notebooks in notebooks/ (committed without outputs; CI executes them).

    python tools/make_notebooks.py
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parents[1] / "notebooks"

NOTEBOOKS = {
    "01_quickstart": [
        ("md", "# trackan quickstart: your log, how the run went, which gains, export\n\n"
               "The workflow on a log of your own: open it (here a bundled MAVLink tlog of a "
               "field run; put your file's path in `LOG`), see how the run went, what would "
               "do better and how sure that is, search gains on the same plant, and write "
               "them in the robot's own format."),
        ("code", "from pathlib import Path\n\nimport trackan as ta\n\n"
                 "LOG = Path('..') / 'data_samples' / 'field_L_sandy_loam_aitsm.tlog'\n"
                 "an = ta.analyse(LOG)   # what `trackan replay LOG` runs\n"
                 "an.plant_model, an.logged_controller"),
        ("md", "## How did the run go\n\nThe log's own row (`logged`): the tracking error of "
               "the logged speed against the logged reference [rad/s], how rough the command "
               "was [V/s], and a verdict. `not_from_log` lists what the results rest on that "
               "the log does not determine (empty: every number rests on this log)."),
        ("code", "met = an.result.metrics\n"
                 "met.loc['logged', ['rmse', 'maxe', 'tv_rate', 'verdict']]"),
        ("code", "an.not_from_log"),
        ("md", "## What would do better, and how sure\n\nEach controller replayed on the "
               "same references against the plant identified from this log, with 90 % "
               "intervals."),
        ("code", "met[['rmse', 'rmse_lo', 'rmse_hi', 'tv_rate', 'tv_rate_lo', 'tv_rate_hi', "
                 "'verdict']]"),
        ("md", "## Which gains\n\nA sweep of PID around its designed gains (each ×0.25 to "
               "×4, the default space of `trackan sweep`) on the same plant, replayed as the "
               "analysis replays."),
        ("code", "from trackan.analysis.sweep import default_space, sweep\n\n"
                 "base = an.result.gains['pid']\nspace, said = default_space('pid', base)\n"
                 "res = sweep(an.run, 'pid', space, method='lhs', n=64, seed=0, base=base,\n"
                 "            plant=an.choice.replay_plant, constraints=['tv_rate<=40'],\n"
                 "            disturbance='exact' if an.choice.fast is not None else None,\n"
                 "            ref_derivative=an.ref_derivative, progress=False)\n"
                 "print(said)\nres.gains_of(res.best), res.metrics_of(res.best)['left']['rmse']"),
        ("md", "## Export\n\nThe chosen gains as a gains file (`trackan replay --gains`) and "
               "as a ROS 2 parameter file."),
        ("code", "from trackan.control.emit import ros2_yaml_text\n\n"
                 "print(res.gains_toml())\n"
                 "print(ros2_yaml_text({'pid': res.gains_of(res.best)}))"),
        ("code", "assert an.determined and res.best is not None\n"
                 "assert set(met.index.get_level_values('controller')) == "
                 "{'logged', 'aitsm', 'smc', 'pid'}"),
    ],
    "02_tuning_sweep": [
        ("md", "# Tuning sweep\n\nSearch corrected-AITSM gains on a sample log; the paper's "
               "Table 1 set is row 0 of the table."),
        ("code", "from pathlib import Path\n\nimport trackan as ta\n"
                 "from trackan.analysis.sweep import Axis, Space, sweep\n\n"
                 "run = ta.FieldRun.read_parquet(Path('..') / "
                 "'data_samples' / 'field_L_sandy_loam_aitsm.parquet')\n"
                 "space = Space('aitsm', (Axis('k1', 0.1, 5, 'log'), Axis('k2', 0.3, 10, 'log'),"
                 " Axis('lambda0', 0.5, 20, 'log'), Axis('eta2', 1, 100, 'log')),"
                 " {'variant': 'corrected'})\n"
                 "res = sweep(run, 'aitsm', space, method='lhs', n=500, seed=1,"
                 " constraints=['tv_rate<=30'], progress=False)\nres.n, res.best"),
        ("code", "res.metrics_of(res.best)"),
        ("code", "res.table.loc[[0], ['k1', 'k2', 'lambda0', 'left.verdict', 'left.stable',"
                 " 'objective']]"),
        ("code", "res.pareto()[['k1', 'k2', 'lambda0', 'eta2', 'objective', 'chatter']]"
                 ".head(10)"),
        ("code", "import plotly.graph_objects as go\nt = res.table\n"
                 "fig = go.Figure(go.Scatter(x=t['objective'], y=t['chatter'], mode='markers',"
                 " marker={'size': 4}, name='sets'))\np = res.pareto()\n"
                 "fig.add_scatter(x=p['objective'], y=p['chatter'], mode='lines+markers',"
                 " name='Pareto')\nfig.update_layout(xaxis_type='log', yaxis_type='log',"
                 " xaxis_title='RMSE (worst side)', yaxis_title='tv_rate', height=350)\nfig"),
        ("code", "print(res.gains_toml())\nassert res.metrics_of(res.best)['left']['rmse'] "
                 "< 0.02"),
    ],
    "03_soil_identification": [
        ("md", "# Soil identification\n\nRig tables made from Wong's values for LETE sand "
               "with 3 % noise, fitted back; then what one plate width cannot tell; then what "
               "a driving log can."),
        ("code", "import numpy as np\n\nfrom trackan.identify import identify_soil\n"
                 "from trackan.model.terrain import SOIL_PRESETS, bekker_pressure, "
                 "janosi_shear\n\nsoil = SOIL_PRESETS['lete-sand']\n"
                 "rng = np.random.default_rng(0)\nz = np.linspace(0.005, 0.08, 25)\n"
                 "plate = [(b, z, bekker_pressure(z, b, soil) * (1 + 0.03 * "
                 "rng.standard_normal(25))) for b in (0.025, 0.05, 0.1, 0.2)]\n"
                 "j = np.linspace(0.001, 0.1, 25)\n"
                 "shear = [(s, j, janosi_shear(j, s, soil) * (1 + 0.03 * "
                 "rng.standard_normal(25))) for s in (3e3, 10e3, 30e3, 60e3)]\n"
                 "fit = identify_soil(plate, shear)\n"
                 "{k: (round(v, 4), round(getattr(soil, k), 4)) for k, v in fit.values.items()}"),
        ("code", "one = identify_soil(plate[:1], shear[:1])\none.determined, one.undetermined,"
                 " one.notes"),
        ("code", "from pathlib import Path\n\nimport trackan as ta\n"
                 "from trackan.identify import identify_soil_from_run\n"
                 "run = ta.FieldRun.read_parquet(Path('..') / 'data_samples' / "
                 "'field_L_sandy_loam_aitsm.parquet')\n"
                 "print('\\n'.join(identify_soil_from_run(run).describe()))"),
    ],
    "04_batch_campaign": [
        ("md", "# A batch campaign on Dask\n\nEvery sample log of one format through import, "
               "identify and replay on a local cluster of worker processes; a re-run skips "
               "what is done."),
        ("code", "import tempfile\nfrom pathlib import Path\n\nfrom trackan.batch.campaign import "
                 "run_batch\n\nlogs = sorted((Path('..') / 'data_samples').glob('*.tlog'))\n"
                 "out = Path(tempfile.mkdtemp()) / 'campaign'\n"
                 "res = run_batch(logs, out, workers=2)\nres.ok, len(res.results)"),
        ("code", "res.results.groupby(['controller', 'side'])[['rmse', 'tv_rate']].median()"),
        ("code", "again = run_batch(logs, out, workers=2)\nassert len(again.skipped) == "
                 "len(logs)\nsorted(p.name for p in (out / 'files').iterdir())"),
    ],
}


def main() -> None:
    HERE.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        nb = new_notebook(cells=[new_markdown_cell(src) if kind == "md" else
                                 new_code_cell(src) for kind, src in cells])
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        for i, c in enumerate(nb.cells):
            c["id"] = f"{name[:2]}-{i}"
        nbformat.write(nb, HERE / f"{name}.ipynb")
        print(HERE / f"{name}.ipynb")


if __name__ == "__main__":
    main()
