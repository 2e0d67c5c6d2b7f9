"""Wrong inputs to every subcommand and what each must get: the table behind docs/reliability.md.

Each `Case` is a command line (with placeholders for the fixtures `make_fixtures` builds),
the exit code it must give, and words its error line must hold. `tests/test_cli_errors.py`
runs them; `tools/make_reliability_table.py` runs them and writes the table into
docs/reliability.md (and the test checks that the table there is current).
"""

from __future__ import annotations

import contextlib
import io
import shlex
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
from cli_case import Case
from cli_cases_files import FILE_CASES, make_wrong_files

from pipevision.cli import main

C = Case
PAIR = "--calib {pair}/calib {pair}/left.png {pair}/right.png"
CAL = "--pattern 9x6 --square 0.025 --out {tmp}/cal --no-progress"
STEREO = "calibrate stereo --left '{pair}/left*.png' --right '{pair}/right*.png'"
BAG = "process-bag {tmp}/none.bag --out {tmp}/out --no-progress"
CTL_IN = "--poses tcp://127.0.0.1:6001 --state tcp://127.0.0.1:6000"
CTL = f"{CTL_IN} --bind tcp://127.0.0.1:*"
PLANT = "--bind tcp://127.0.0.1:* --refs tcp://127.0.0.1:6002"
STREAM = "stream render --n 1 --scale 0.25 --start-delay 0 --endpoint tcp://127.0.0.1:*"

CASES: tuple[Case, ...] = (
    # the command itself
    C("no command", "", 2),
    C("unknown command", "detekt", 2, ("invalid choice", "detekt")),
    C("calibrate without what", "calibrate", 2),
    C("sim without what", "sim", 2),
    # render
    C("negative seed", "render --seed -1 --out {tmp}/r", 2, ("--seed", ">= 0", "-1")),
    C("seed not a number", "render --seed abc --out {tmp}/r", 2, ("--seed", "whole number")),
    C("--out is an existing file", "render --out {file}", 2, ("--out", "existing file")),
    C("--out below a file", "render --out {file}/sub", 2, ("--out", "is a file")),
    C("unknown water", "render --water murky --out {tmp}/r", 2, ("murky", "clear")),
    C("water given as --condition", "render --condition night --out {tmp}/r", 2, ("--water",)),
    C("binning 3", "render --binning 3 --out {tmp}/r", 2, ("--binning", "invalid choice")),
    C("no --out", "render", 2, ("--out", "required")),
    C("missing calibration", "render --calib {tmp}/nope --out {tmp}/r", 3, ("nope",)),
    # detect
    C(
        "negative gravity, space form",
        f"detect {PAIR} --gravity -0.03,0.6,0.8",
        0,
        ("T_cam_pipe: given",),
        render=True,
    ),  # fmt: skip
    C("zero gravity", f"detect {PAIR} --gravity 0,0,0", 2, ("--gravity", "zero vector")),
    C("gravity of 2 numbers", f"detect {PAIR} --gravity 1,2", 2, ("--gravity", "3 comma")),
    C("gravity not numbers", f"detect {PAIR} --gravity a,b,c", 2, ("--gravity", "numbers")),
    C("gravity with inf", f"detect {PAIR} --gravity inf,0,1", 2, ("--gravity", "finite")),
    C("joints of 3 numbers", f"detect {PAIR} --joints 1,2,3", 2, ("--joints", "7 comma")),
    C("zero radius", f"detect {PAIR} --radius 0", 2, ("--radius", "> 0")),
    C("negative radius", f"detect {PAIR} --radius -0.05", 2, ("--radius", "> 0", "-0.05")),
    C("NaN radius", f"detect {PAIR} --radius nan", 2, ("--radius", "finite")),
    C("radius not a number", f"detect {PAIR} --radius big", 2, ("--radius", "a number")),
    C("negative length", f"detect {PAIR} --length -1", 2, ("--length", "> 0")),
    C("zero length", f"detect {PAIR} --length 0", 2, ("--length", "> 0")),
    C("infinite length", f"detect {PAIR} --length inf", 2, ("--length", "finite")),
    C("bit depth 4", f"detect {PAIR} --bit-depth 4", 2, ("--bit-depth", "8-16")),
    C("bit depth 17", f"detect {PAIR} --bit-depth 17", 2, ("--bit-depth", "8-16")),
    C("rerun target not .rrd", f"detect {PAIR} --rerun out.txt", 2, ("--rerun", ".rrd")),
    C(
        "rerun to an unwritable path",
        f"detect {PAIR} --rerun {{file}}/x.rrd",
        4,
        ("--rerun", "cannot write", "is a file"),
    ),  # fmt: skip
    C("missing calibration folder", "detect --calib {tmp}/nope a.png b.png", 3, ("nope",)),
    C(
        "missing right image",
        "detect --calib {pair}/calib {pair}/left.png {tmp}/r.png",
        3,
        ("r.png", "no such image"),
    ),  # fmt: skip
    C(
        "left image not an image",
        "detect --calib {pair}/calib {file} {pair}/right.png",
        3,
        ("truth.json", "not a readable image"),
    ),  # fmt: skip
    C("no right image given", "detect --calib {pair}/calib {pair}/left.png", 2, ("right",)),
    C(
        "grey left image",
        "detect --calib {pair}/calib {pair}/grey.png {pair}/right.png",
        3,
        ("grey.png", "colour BGR", "HSV ROI"),
    ),  # fmt: skip
    C(
        "truncated JPEG",
        "detect --calib {pair}/calib {pair}/cut.jpg {pair}/right.png",
        3,
        ("cut.jpg", "truncated JPEG"),
    ),  # fmt: skip
    C(
        "16-bit values above --bit-depth",
        "detect --calib {pair}/calib {pair}/deep.png {pair}/right.png --bit-depth 12",
        3,
        ("deep.png", "above 4095", "--bit-depth"),
    ),  # fmt: skip
    # demo
    C("demo: negative seed", "demo --seed -2 --no-record", 2, ("--seed", ">= 0")),
    C("demo: unsupported scale", "demo --scale 0.3 --no-record", 2, ("image_scale", "0.25")),
    C("demo: perception auto", "demo --perception auto", 2, ("--perception", "invalid choice")),
    C("demo: --out is a file", "demo --out {file}", 2, ("--out", "existing file")),
    # sim
    C("zero vision rate", "sim trial --vision-rate 0", 2, ("--vision-rate", "> 0")),
    C("NaN vision rate", "sim trial --vision-rate nan", 2, ("--vision-rate", "finite")),
    C(
        "vision rate off the arm period",
        "sim trial --vision-rate 7",
        2,
        ("vision period", "multiple of the arm period"),
    ),  # fmt: skip
    C("trial: negative seed", "sim trial --seed -1", 2, ("--seed", ">= 0")),
    C("trial: zero scale", "sim trial --scale 0", 2, ("--scale", "0.05-2")),
    C("trial: unsupported scale", "sim trial --scale 0.3", 2, ("image_scale",)),
    C("campaign: negative n", "sim campaign --n -3 --out {tmp}/c", 2, ("--n", ">= 1", "-3")),
    C("campaign: zero n", "sim campaign --n 0 --out {tmp}/c", 2, ("--n", ">= 1")),
    C("campaign: zero workers", "sim campaign --workers 0 --out {tmp}/c", 2, ("--workers",)),
    C(
        "campaign: unknown condition",
        "sim campaign --conditions foggy --n 1 --out {tmp}/c",
        2,
        ("foggy", "dvl_filtered_compensation"),
    ),  # fmt: skip
    C("campaign: --out is a file", "sim campaign --out {file}", 2, ("--out", "existing file")),
    C("trial: unknown scheme", "sim trial --scheme rauvi", 2, ("rauvi", "sequential")),
    C(
        "campaign: unknown scheme",
        "sim campaign --schemes icat,pandora --n 1 --out {tmp}/c",
        2,
        ("pandora", "no_activations"),
    ),  # fmt: skip
    C(
        "campaign: --scheduler not tcp://",
        "sim campaign --scheduler http://10.0.0.5:8786 --out {tmp}/c",
        2,
        ("--scheduler", "tcp://HOST:PORT", "http://10.0.0.5:8786"),
    ),  # fmt: skip
    C(
        "campaign: --scheduler without a port",
        "sim campaign --scheduler tcp://10.0.0.5 --out {tmp}/c",
        2,
        ("--scheduler", "tcp://HOST:PORT"),
    ),  # fmt: skip
    C(
        "campaign: --scheduler port 70000",
        "sim campaign --scheduler tcp://127.0.0.1:70000 --out {tmp}/c",
        2,
        ("--scheduler", "tcp://HOST:PORT", "70000"),
    ),  # fmt: skip
    C(
        "campaign: no scheduler at the address",
        "sim campaign --scheduler tcp://127.0.0.1:1 --n 1 --no-progress --out {tmp}/c",
        4,
        ("no Dask scheduler answers at tcp://127.0.0.1:1", "dask scheduler"),
    ),  # fmt: skip
    C(
        "campaign: unknown scheduler host",
        "sim campaign --scheduler tcp://no-such-host.invalid:8786 --n 1 --out {tmp}/c",
        4,
        ("unknown host", "no-such-host.invalid"),
    ),  # fmt: skip
    C(
        "campaign: --workers and --scheduler",
        "sim campaign --workers 2 --scheduler tcp://127.0.0.1:1 --out {tmp}/c",
        2,
        ("--workers", "--scheduler", "give one"),
    ),  # fmt: skip
    # calibrate
    C(
        "air calibration without a housing",
        f"{STEREO} {CAL} --air-calib {{tmp}}",
        2,
        ("--air-calib", "--housing flat"),
    ),  # fmt: skip
    C(
        "water index below 1",
        f"{STEREO} {CAL} --housing flat --n-water 0.5",
        2,
        ("n_water", "refractive index >= 1"),
    ),  # fmt: skip
    C(
        "negative subpix window",
        f"{STEREO} {CAL} --subpix-window -3",
        2,
        ("--subpix-window", ">= 1"),
    ),  # fmt: skip
    C("zero subpix window", f"{STEREO} {CAL} --subpix-window 0", 2, ("--subpix-window",)),
    C(
        "infinite square",
        f"{STEREO} --pattern 9x6 --square inf --out {{tmp}}/c",
        2,
        ("--square", "finite"),
    ),  # fmt: skip
    C("zero square", f"{STEREO} --pattern 9x6 --square 0 --out {{tmp}}/c", 2, ("--square",)),
    C(
        "pattern 9by6",
        f"{STEREO} --pattern 9by6 --square 0.02 --out {{tmp}}/c",
        2,
        ("--pattern", "COLSxROWS"),
    ),  # fmt: skip
    C("pattern 1x6", f"{STEREO} --pattern 1x6 --square 0.02 --out {{tmp}}/c", 2, ("--pattern",)),
    C("zero min views", f"{STEREO} {CAL} --min-views 0", 2, ("--min-views", ">= 1")),
    C(
        "same images as left and right",
        "calibrate stereo --left '{pair}/views/left*.png' --right '{pair}/views/left*.png' "
        f"{CAL}",
        3,
        ("identical left and right", "left0.png"),
    ),  # fmt: skip
    C("zero workers", f"{STEREO} {CAL} --workers 0", 2, ("--workers", ">= 1")),
    C(
        "calibrate --out is a file",
        f"{STEREO} --pattern 9x6 --square 0.02 --out {{file}}",
        2,
        ("--out", "existing file"),
    ),  # fmt: skip
    C(
        "unquoted glob",
        "calibrate stereo --left {pair}/views/left0.png {pair}/views/left1.png "
        "{pair}/views/left2.png --right {pair}/views/right0.png {pair}/views/right1.png "
        f"{{pair}}/views/right2.png {CAL}",
        2,
        ("quote the glob", "--left '", "views/left*.png'", "--right '"),
    ),  # fmt: skip
    C(
        "glob matches nothing",
        f"calibrate stereo --left '{{tmp}}/l*.png' --right x {CAL}",
        3,
        ("no left images match", "quote"),
    ),  # fmt: skip
    C(
        "folder named run[1]",
        "calibrate stereo --left '{pair}/run[1]/left*.png' "
        f"--right '{{pair}}/run[1]/right*.png' {CAL}",
        3,
        ("9x6", "not found"),
    ),  # fmt: skip
    C(
        "system: no images",
        f"calibrate system --images '{{tmp}}/i*.png' {CAL}",
        3,
        ("no calibration images match",),
    ),  # fmt: skip
    C(
        "system: unit km",
        f"calibrate system --images x {CAL} --poses-unit km",
        2,
        ("--poses-unit", "invalid choice"),
    ),  # fmt: skip
    # process-bag
    C("negative tolerance", f"{BAG} --tolerance-ms -5", 2, ("--tolerance-ms", "> 0", "-5")),
    C("NaN tolerance", f"{BAG} --tolerance-ms nan", 2, ("--tolerance-ms", "finite")),
    C("zero tolerance", f"{BAG} --tolerance-ms 0", 2, ("--tolerance-ms", "> 0")),
    C(
        "bag: --out is a file",
        "process-bag {tmp}/none.bag --out {file}",
        2,
        ("--out", "existing file"),
    ),  # fmt: skip
    C("bag: zero workers", f"{BAG} --workers 0", 2, ("--workers", ">= 1")),
    C("bag: format xml", f"{BAG} --format xml", 2, ("--format", "invalid choice")),
    C(
        "bag: processor without colon",
        f"{BAG} --processor mymodule",
        2,
        ("--processor", "MODULE:FUNCTION"),
    ),  # fmt: skip
    C("bag: imu frame up", f"{BAG} --imu-frame up", 2, ("--imu-frame", "invalid choice")),
    C("bag: no bag given", "process-bag --out {tmp}/out", 2, ("BAG",)),
    C("bag: --rerun without a target", f"{BAG} --rerun", 2, ("--rerun takes a TARGET", "{bag}")),
    C("bag: --rerun not .rrd", f"{BAG} --rerun out.txt", 2, ("--rerun", "FILE.rrd", "web")),
    C(
        "bag: one --rerun file for two bags",
        "process-bag {tmp}/a.bag {tmp}/b.bag --out {tmp}/out --rerun {tmp}/x.rrd",
        2,
        ("--rerun", "one recording file for 2 bags", "{bag}"),
    ),  # fmt: skip
    C(
        "bag: --rerun web for two bags",
        "process-bag {tmp}/a.bag {tmp}/b.bag --out {tmp}/out --rerun web",
        2,
        ("--rerun web", "one bag", "rerun+http://"),
    ),  # fmt: skip
    C(
        "bag: --rerun below a file",
        f"{BAG} --rerun {{file}}/x.rrd",
        4,
        ("--rerun", "cannot write", "is a file"),
    ),  # fmt: skip
    C(
        "bag: --save-overlays every:0",
        f"{BAG} --save-overlays every:0",
        2,
        ("--save-overlays", "misses, all or every:N"),
    ),  # fmt: skip
    C("bag: --save-overlays some", f"{BAG} --save-overlays some", 2, ("--save-overlays",)),
    C(
        "bag: --scheduler not tcp://",
        f"{BAG} --scheduler 10.0.0.5:8786",
        2,
        ("--scheduler", "tcp://HOST:PORT"),
    ),  # fmt: skip
    C(
        "bag: no scheduler at the address",
        f"{BAG} --scheduler tcp://127.0.0.1:1",
        4,
        ("no Dask scheduler answers at tcp://127.0.0.1:1",),
    ),  # fmt: skip
    C(
        "bag: not a bag",
        "process-bag {file} --out {tmp}/out --no-progress",
        3,
        ("truth.json", "text file, not a bag"),
    ),  # fmt: skip
    # stream
    C(
        "port 99999",
        f"{STREAM[: STREAM.index(' --endpoint')]} --endpoint tcp://127.0.0.1:99999",
        2,
        ("--endpoint", "1-65535", "99999"),
    ),  # fmt: skip
    C("port 0", "stream render --endpoint tcp://127.0.0.1:0", 2, ("--endpoint", "1-65535")),
    C("no port", "stream render --endpoint tcp://127.0.0.1", 2, ("--endpoint", "PORT")),
    C("http endpoint", "stream render --endpoint http://x:80", 2, ("--endpoint", "tcp://")),
    C(
        "ipc path in use",
        "stream render --n 1 --start-delay 0 --endpoint ipc://{tmp}/busy.ipc",
        4,
        ("busy.ipc", "another process"),
        setup="ipc_busy",
    ),  # fmt: skip
    C("zero max frames", "stream render --max-frames 0", 2, ("--max-frames", ">= 1")),
    C("negative start delay", "stream render --start-delay -1", 2, ("--start-delay", ">= 0")),
    C("NaN start delay", "stream render --start-delay nan", 2, ("--start-delay", "finite")),
    C("zero max age", "stream render --max-age 0", 2, ("--max-age", "> 0")),
    C("stream: zero frames to render", "stream render --n 0", 2, ("--n", ">= 1")),
    C("stream: negative seed", "stream render --seed -1", 2, ("--seed", ">= 0")),
    C("stream: zero tolerance", "stream render --tolerance-ms 0", 2, ("--tolerance-ms",)),
    C("image folder without --calib", "stream {pair}", 2, ("image folder needs --calib",)),
    C("unknown source", "stream {tmp}/nope.txt --calib {pair}/calib", 3, ("nope.txt", "render")),
    C(
        "a bug in a processor",
        "stream {pair} --calib {pair}/calib --processor cli_cases:broken_factory",
        70,
        ("internal error", "--debug"),
    ),  # fmt: skip
    C(
        "processor not a function",
        "stream {pair} --calib {pair}/calib --processor os:sep",
        2,
        ("--processor", "is a str, not a function"),
    ),  # fmt: skip
    C(
        "processor of no argument",
        "stream {pair} --calib {pair}/calib --processor cli_cases:no_argument_factory",
        2,
        ("--processor", "takes ()", "factory(calib_dir)"),
    ),  # fmt: skip
    C(
        "processor of two arguments",
        "stream {pair} --calib {pair}/calib --processor cli_cases:two_argument_factory",
        2,
        ("--processor", "(calib_dir, scale)", "missing"),
    ),  # fmt: skip
    C(
        "processor factory returning a function",
        "stream {pair} --calib {pair}/calib --processor cli_cases:function_factory",
        2,
        ("returned a function", "expected a Processor"),
    ),  # fmt: skip
    C("sim: source without an endpoint", "stream sim:", 2, ("sim:", "tcp://127.0.0.1:6000")),
    C("sim: source with an http endpoint", "stream sim:http://x:80", 2, ("sim:", "tcp://")),
    C("sim: source on port *", "stream sim:tcp://127.0.0.1:*", 2, ("sim:", "binding")),
    C(
        "sim: unsupported scale",
        "stream sim:tcp://127.0.0.1:6000 --scale 0.3",
        2,
        ("image_scale", "0.25"),
    ),
    C(
        "sim: zero idle timeout",
        "stream sim:tcp://127.0.0.1:6000 --idle-timeout 0",
        2,
        ("--idle-timeout", "> 0"),
    ),
    # control (the adapter process)
    C("control without flags", "control", 2, ("--poses", "--state", "--bind", "required")),
    C("control: no --bind", f"control {CTL_IN}", 2, ("--bind", "required")),
    C(
        "control: http --poses",
        "control --poses http://x:80 --state tcp://127.0.0.1:6000 --bind tcp://127.0.0.1:*",
        2,
        ("--poses", "tcp://"),
    ),
    C(
        "control: --state on port *",
        "control --poses tcp://127.0.0.1:6001 --state tcp://127.0.0.1:* --bind tcp://127.0.0.1:*",
        2,
        ("--state", "binding"),
    ),
    C(
        "control: --bind without port",
        f"control {CTL_IN} --bind tcp://127.0.0.1",
        2,
        ("--bind", "PORT"),
    ),
    C(
        "control: --bind port 70000",
        f"control {CTL_IN} --bind tcp://127.0.0.1:70000",
        2,
        ("--bind", "1-65535"),
    ),
    C(
        "control: unknown condition",
        f"control {CTL} --condition murky",
        2,
        ("murky", "dvl_filtered_compensation"),
    ),
    C("control: unsupported scale", f"control {CTL} --scale 0.3", 2, ("image_scale", "0.25")),
    C("control: zero stale abort", f"control {CTL} --stale-abort 0", 2, ("--stale-abort", "> 0")),
    C("control: unknown start", f"control {CTL} --start beach", 2, ("--start", "invalid choice")),
    # sim plant (the plant process)
    C("plant without flags", "sim plant", 2, ("--bind", "--refs", "required")),
    C("plant: no --refs", "sim plant --bind tcp://127.0.0.1:*", 2, ("--refs", "required")),
    C(
        "plant: --refs on port *",
        "sim plant --bind tcp://127.0.0.1:* --refs tcp://*:6002",
        2,
        ("--refs", "binding"),
    ),
    C(
        "plant: --bind ftp",
        "sim plant --bind ftp://x:1 --refs tcp://127.0.0.1:6002",
        2,
        ("--bind", "tcp://"),
    ),
    C("plant: zero rate", f"sim plant {PLANT} --rate 0", 2, ("--rate", "> 0")),
    C("plant: negative duration", f"sim plant {PLANT} --duration -1", 2, ("--duration", "> 0")),
    C(
        "plant: unknown condition",
        f"sim plant {PLANT} --condition murky",
        2,
        ("murky", "dvl_filtered_compensation"),
    ),
    C("plant: unsupported scale", f"sim plant {PLANT} --scale 0.3", 2, ("image_scale", "0.25")),
    # demo --processes
    C(
        "demo --processes with truth perception",
        "demo --processes --perception truth",
        2,
        ("--processes", "--perception truth"),
    ),
    C("demo --processes: zero rate", "demo --processes --rate 0", 2, ("--rate", "> 0")),
    C(
        "demo --processes: unsupported scale",
        "demo --processes --scale 0.3",
        2,
        ("image_scale", "0.25"),
    ),
    # view
    C("missing recording", "view {tmp}/none.rrd --verify", 3, ("none.rrd", "not found")),
    C("not a recording", "view {file} --verify", 3, ("truth.json", "not a rerun recording")),
    C("view port 0", "view x.rrd --web --port 0", 2, ("--port", "1-65534")),
    C(
        "view a window without a display",
        "view {wrong}/empty.rrd",
        2,
        ("no screen", "--web"),
        setup="no_display",
    ),  # fmt: skip
    C("view port 70000", "view x.rrd --web --port 70000", 2, ("--port", "1-65534")),
    # config (settings files)
    C("config without what", "config", 2, ("--defaults",)),
    C(
        "settings file, unknown key",
        f"detect {PAIR} --config {{pair}}/bad_key.yaml",
        2,
        ("radius_mm",),
    ),
    C(
        "settings file, wrong type",
        f"detect {PAIR} --config {{pair}}/bad_type.yaml",
        2,
        ("radius_m", "expected a number", "big"),
    ),
    C("settings file missing", f"detect {PAIR} --config {{tmp}}/none.yaml", 2, ("none.yaml",)),
    C("settings file not a mapping", "config --check {pair}/list.yaml", 2, ("list.yaml",)),
    C("settings file checked", "config --check {pair}/bad_type.yaml", 2, ("radius_m", "big")),
    # tried as a new user (issue 28): values beyond sense, an input as output, wrong kinds
    C(
        "render: more clutter than labels",
        "render --rocks 100000 --out {tmp}/r",
        2,
        ("at most 156 clutter items",),
    ),
    C(
        "campaign: 1e20 trials",
        "sim campaign --n 99999999999999999999 --out {tmp}/c",
        2,
        ("--n", "at most 100000"),
    ),
    C(
        "campaign: no scheme",
        "sim campaign --n 1 --schemes '' --out {tmp}/c",
        2,
        ("--schemes names no scheme", "icat"),
    ),
    C(
        "bag: tolerance 1e308 ms",
        f"{BAG} --tolerance-ms 1e308",
        2,
        ("--tolerance-ms", "at most 1000"),
    ),
    C(
        "stream: start delay 1e308 s",
        "stream render --start-delay 1e308",
        2,
        ("--start-delay", "at most 3600"),
    ),
    C(
        "tune: a box outside the images",
        "tune --calib {pair}/calib {pair} --out {tmp}/t.yaml --box 0,0,99999,99999",
        2,
        ("the box", "not inside the 323x241"),
    ),
    C(
        "tune: a box of the whole image",
        "tune --calib {pair}/calib {pair} --out {tmp}/t.yaml --box 0,0,323,241",
        2,
        ("covers most of", "round the pipe"),
    ),
    C(
        "tune: an image file as the folder",
        "tune --calib {pair}/calib {pair}/left.png --out {tmp}/t.yaml",
        3,
        ("is a file", "folder holding the left"),
    ),
    C(
        "detect: overlay onto the left image",
        f"detect {PAIR} --save-overlay {{pair}}/left.png",
        2,
        ("--save-overlay", "is an input image"),
    ),
    C(
        "detect: overlay under /proc",
        f"detect {PAIR} --save-overlay /proc/o.png",
        4,
        ("--save-overlay", "kernel file system"),
    ),
    C(
        "config: --defaults and --check",
        "config --defaults --check {pair}/bad_key.yaml",
        2,
        ("one of --defaults", "--check"),
    ),
    C("render: an empty --out", "render --out ''", 2, ("--out", "empty")),
    C("view: a folder", "view {tmp} --verify", 3, ("is a folder", ".rrd")),
    C(
        "stream: a capitalised source",
        "stream Render --n 1 --start-delay 0 --endpoint tcp://127.0.0.1:*",
        3,
        ("no such file or folder", "did you mean render"),
    ),
    C(
        "system: neither joints nor poses",
        f"calibrate system --images '{{pair}}/left*.png' {CAL} --calib {{pair}}/calib",
        2,
        ("exactly one of --joints FILE and --poses FILE",),
    ),
    C(
        "detect: one image as both",
        "detect --calib {pair}/calib {pair}/left.png {pair}/left.png",
        3,
        ("the same picture",),
    ),
    C(
        "detect: joints in degrees",
        f"detect {PAIR} --joints 0,45,90,0,30,0,0",
        2,
        ("--joints", "radians"),
    ),
    C(
        "config: a key given twice",
        "config --check {pair}/twice.yaml",
        2,
        ("radius_m", "given twice"),
    ),
    C(
        "stream: host 256.1.1.1",
        "stream render --endpoint tcp://256.1.1.1:17052",
        2,
        ("--endpoint", "not an IPv4 address"),
    ),
    C(
        "stream: an ipc path too long",
        "stream render --endpoint ipc:///tmp/" + "a" * 150,
        2,
        ("--endpoint", "at most 107"),
    ),
    C(
        "trial: a recording of another kind",
        "sim trial --rerun {tmp}/t.txt",
        2,
        ("--rerun", "FILE.rrd", "web"),
    ),
    C(
        "trial: a recording under /proc",
        "sim trial --rerun /proc/t.rrd",
        4,
        ("--rerun", "kernel file system"),
    ),
    C(
        "detect: the right camera on the left",
        "detect --calib {pair}/calib_swapped {pair}/left.png {pair}/right.png",
        3,
        ("swapped",),
    ),
    C(
        "detect: a baseline in millimetres",
        "detect --calib {pair}/calib_mm {pair}/left.png {pair}/right.png",
        3,
        ("baseline", "5 m"),
    ),
    C(
        "demo: --rate without --processes",
        "demo --rate 2 --no-record",
        2,
        ("--rate", "--processes"),
    ),
    C(
        "detect: an empty left.yaml",
        "detect --calib {pair}/calib_empty {pair}/left.png {pair}/right.png",
        3,
        ("left.yaml is empty",),
    ),
    C(
        "render: --out under /proc",
        "render --out /proc/rel_out",
        2,
        ("--out", "cannot be created in /proc"),
    ),
    *FILE_CASES,
)


def no_argument_factory() -> object:
    """A factory that takes no calibration folder (a wrong signature)."""
    raise AssertionError("never called")


def two_argument_factory(calib_dir: Path, scale: float) -> object:
    """A factory that needs more than the calibration folder (a wrong signature)."""
    raise AssertionError("never called")


def function_factory(calib_dir: Path) -> object:
    """A factory returning a plain function instead of a Processor."""
    return lambda frame: {}


def broken_factory(calib_dir: Path) -> object:
    """A processor factory with a bug (for the internal-error case)."""
    raise ValueError("a bug in the processor factory")


def interrupted_in_c_factory(calib_dir: Path) -> object:
    """A Ctrl-C that C code calling Python back catches, then its caller fails: what numba does
    when interrupted while compiling (llvmlite's object-cache callback gets the KeyboardInterrupt,
    numba then raises "no compiled object yet")."""
    import ctypes

    compare = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)

    def interrupted(a: int, b: int) -> int:
        raise KeyboardInterrupt

    values = (ctypes.c_int * 2)(2, 1)
    ctypes.CDLL(None).qsort(values, 2, ctypes.sizeof(ctypes.c_int), compare(interrupted))
    raise RuntimeError("no compiled object yet for <Library 'band_pass'>")


def interrupted_in_a_kernel_factory(calib_dir: Path) -> object:
    """A Ctrl-C that comes as a compiled kernel returns: CPython raises SystemError ("returned a
    result with an exception set") with the KeyboardInterrupt as its cause (seen in
    process-bag, find_terminals)."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as err:
        message = "CPUDispatcher(<function find_terminals>) returned a result with an exception set"
        raise SystemError(message) from err


def _write_bad_images(pair: Path, w: int, h: int) -> None:
    """{pair}/grey.png (one channel), cut.jpg (truncated), deep.png (16-bit, values > 4095)."""
    import cv2
    import numpy as np

    ramp = np.tile(np.linspace(0, 255, w).astype(np.uint8), (h, 1))
    cv2.imwrite(str(pair / "grey.png"), ramp)
    ok, jpg = cv2.imencode(".jpg", cv2.merge([ramp, ramp[::-1], 255 - ramp]))
    (pair / "cut.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    cv2.imwrite(str(pair / "deep.png"), np.full((h, w, 3), 5000, np.uint16))


def make_fixtures(root: Path, render: bool = True) -> dict[str, str]:
    """{pair}: left.png, right.png, calib/ (323x241), truth.json ({file}), run[1]/, views/.

    With `render` the pair is a rendered scene with the pipe in view (a few seconds);
    without, the images are blank (enough for every case that does not detect).
    """
    import cv2
    import numpy as np

    from pipevision.calib_files import load_stereo, save_stereo
    from pipevision.sim.render.files import DEFAULT_CALIB

    pair = root / "pair"
    pair.mkdir(parents=True)
    rig = load_stereo(DEFAULT_CALIB).scaled(0.25)
    if render:
        from pipevision.sim.render.files import render_to_folder

        save_stereo(rig, root / "small_calib")
        render_to_folder(pair, seed=0, calib=root / "small_calib")
    else:
        save_stereo(rig, pair / "calib")
        for side, level in (("left", 90), ("right", 91)):  # two views, not one file twice
            blank = np.full((rig.left.height, rig.left.width, 3), level, np.uint8)
            cv2.imwrite(str(pair / f"{side}.png"), blank)
        (pair / "truth.json").write_text("{}")
    (pair / "bad_key.yaml").write_text("radius_mm: 0.05\n")
    (pair / "bad_type.yaml").write_text("radius_m: big\n")
    (pair / "list.yaml").write_text("- radius_m\n")
    (pair / "twice.yaml").write_text("radius_m: 0.05\nradius_m: 50\n")
    _write_bad_images(pair, rig.left.width, rig.left.height)
    for name, factor in (("calib_swapped", -1.0), ("calib_mm", 1000.0)):  # right on the left;
        shutil.copytree(pair / "calib", pair / name)  # the baseline written in millimetres
        yml = pair / name / "right.yaml"
        doc = yaml.safe_load(yml.read_text())
        doc["projection_matrix"]["data"][3] *= factor
        yml.write_text(yaml.safe_dump(doc))
    shutil.copytree(pair / "calib", pair / "calib_empty")
    (pair / "calib_empty" / "left.yaml").write_text("")
    (pair / "run[1]").mkdir()
    (pair / "views").mkdir()
    for side in ("left", "right"):
        shutil.copy(pair / f"{side}.png", pair / "run[1]" / f"{side}.png")
        for i in range(3):
            shutil.copy(pair / f"{side}.png", pair / "views" / f"{side}{i}.png")
    wrong = make_wrong_files(root, pair)
    return {"pair": str(pair), "file": str(pair / "truth.json"), "wrong": str(wrong)}


@dataclass(frozen=True)
class Outcome:
    """What a case got."""

    code: int
    stdout: str
    stderr: str

    @property
    def message(self) -> str:
        """The error line (the last `...: error: ...` line of stderr), or ''."""
        lines = [ln for ln in self.stderr.splitlines() if ": error: " in ln]
        return lines[-1] if lines else ""

    @property
    def text(self) -> str:
        """The error line, or without one the first line of stdout (a report, a usage)."""
        return self.message or (self.stdout.splitlines() or [""])[0]


@contextlib.contextmanager
def _setup(name: str | None, tmp: Path) -> Iterator[None]:
    if name == "no_display":
        import os
        from unittest import mock

        gone = {k: "" for k in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
        with mock.patch.dict(os.environ, gone):
            yield
        return
    if name != "ipc_busy":
        yield
        return
    from pipevision.io.stream.poses import PosePublisher

    with PosePublisher(f"ipc://{tmp}/busy.ipc"):
        yield


def run_case(case: Case, fixtures: dict[str, str], tmp: Path) -> Outcome:
    """Run one case in this process through `pipevision.cli.main`."""
    argv = shlex.split(case.argv.format(tmp=tmp, **fixtures))
    out, err = io.StringIO(), io.StringIO()
    with _setup(case.setup, tmp), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return Outcome(code, out.getvalue(), err.getvalue())


def doc_message(outcome: Outcome, fixtures: dict[str, str], tmp: Path) -> str:
    """The error line as the doc shows it: fixture paths as placeholders, `|` escaped."""
    text = outcome.text
    for key, value in sorted(fixtures.items(), key=lambda kv: -len(kv[1])):
        text = text.replace(value, "{" + key + "}")
    text = text.replace(str(tmp), "{tmp}")
    text = text.replace("|", "\\|")
    return text if len(text) <= 400 else text[:397] + "..."


def markdown_table(rows: list[tuple[Case, str]]) -> str:
    """The doc table: the mistake, the command line, the exit code, the message."""
    lines = [TABLE_HEAD, *(markdown_row(case, message) for case, message in rows)]
    return "\n".join(lines) + "\n"


TABLE_HEAD = (
    "| Wrong input | Command line (`pipevision ...`) | Exit | What it gets |\n|---|---|---|---|"
)


def markdown_row(case: Case, message: str) -> str:
    """One row of the doc table."""
    argv = case.argv.replace("|", "\\|")
    return f"| {case.what} | `{argv}` | {case.code} | {message} |"
