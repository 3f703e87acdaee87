"""A campaign as a separate process (the client a test kills), exiting as the CLI would.

python campaign_script.py FOLDER N (--jobs J | --scheduler ADDR) [--gated-from K] [--gate FILE]
                          [--raise-at I]
"""

from __future__ import annotations

import argparse
import signal
import sys

from campaign_tasks import work

from exo_codmp.campaign import CampaignFolder, Task, campaign_exit, run_campaign


def tasks(n: int, gated_from: int | None, raise_at: int | None) -> list[Task]:
    out = []
    for i in range(n):
        inp: dict[str, object] = {"i": i}
        if gated_from is not None and i >= gated_from:
            inp["gated"] = True
        if raise_at is not None and i == raise_at:
            inp["raise"] = True
        out.append(Task(inputs=inp, seed=100 + i))
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    p.add_argument("n", type=int)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--scheduler", default=None)
    p.add_argument("--gated-from", type=int, default=None)
    p.add_argument("--gate", default="")
    p.add_argument("--raise-at", type=int, default=None)
    a = p.parse_args()
    # Ctrl-C raises KeyboardInterrupt, as in a terminal, even when this process was started
    # with SIGINT ignored (a background job of a non-interactive shell, e.g. a CI runner)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    folder = CampaignFolder.open(a.folder, command="test-campaign")
    try:
        res = run_campaign(work, tasks(a.n, a.gated_from, a.raise_at),
                           {"scale": 1.5, "gate": a.gate}, jobs=a.jobs, scheduler=a.scheduler,
                           folder=folder, progress=sys.stderr, label="test")
    except KeyboardInterrupt:  # as the CLI (exo_codmp.cli.main) reports Ctrl-C
        print("exo-codmp: interrupted", file=sys.stderr)
        return 130
    folder.finish()
    print(f"reused {res.reused} computed {res.computed} failed {len(res.failures)}",
          file=sys.stderr)
    return campaign_exit("test-campaign", res)


if __name__ == "__main__":
    sys.exit(main())
