"""Reading field logs into a FieldRun: `open_run`, `sniff_format`, `log_info`; writers in
`trackan.io.write`.

The front door only: the names below are defined in

* `trackan.io.sniff`: formats by content (`sniff_format`, `FORMATS`, `FAMILY`);
* `trackan.io.open`: `open_run` and the resolution of the signal map;
* `trackan.io.info`: `log_info` and `starter_map`, from the files' summaries;
* `trackan.io._liberrors`: `library_errors`, the reading libraries' error types;
* `trackan.io._limits`: the reading budget (`MAX_MEMORY`) and `check_regular_file`;
* `trackan.io.mapping`: signal maps and presets (`PRESETS`, `PRESET_NAMES`).
"""

from __future__ import annotations

from trackan.io._liberrors import library_errors
from trackan.io._limits import MAX_MEMORY, check_regular_file
from trackan.io.info import log_info, starter_map
from trackan.io.mapping import PRESET_NAMES, PRESETS
from trackan.io.open import open_run
from trackan.io.sniff import FAMILY, FORMATS, sniff_format

__all__ = ["FAMILY", "FORMATS", "MAX_MEMORY", "PRESETS", "PRESET_NAMES", "check_regular_file",
           "library_errors", "log_info", "open_run", "sniff_format", "starter_map"]
