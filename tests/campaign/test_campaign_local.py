"""The campaign layer on local processes (no Dask needed): resume after the client was killed,
a worker process killed mid-task, a raising task, the output contract on campaign folders."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest
from campaign_helpers import poll, records, run_script, start_script  # type: ignore[import-not-found]
from campaign_tasks import work  # type: ignore[import-not-found]

from exo_codmp.campaign import (
    CampaignFolder,
    Task,
    campaign_exit,
    canonical_json,
    run_campaign,
    task_key,
)
from exo_codmp.errors import InputError
from exo_codmp.output_contract import OutputRefused, claim_output

SETTINGS = {"scale": 1.5, "gate": ""}


def _tasks(n: int) -> list[Task]:
    return [Task(inputs={"i": i}, seed=100 + i) for i in range(n)]


def _direct(i: int, seed: int, settings: dict[str, object] = SETTINGS) -> object:
    """The oracle: the task function called here, in this process."""
    return json.loads(json.dumps(work({"i": i}, settings, seed), default=list))


def test_results_are_assembled_by_key_in_any_order(tmp_path: Path) -> None:
    tasks = _tasks(7)
    one = run_campaign(work, tasks, SETTINGS, jobs=1)
    two = run_campaign(work, list(reversed(tasks)), SETTINGS, jobs=2)
    assert one.ok and two.ok and one.computed == 7 and one.reused == 0
    assert [r["i"] for r in one.ordered()] == list(range(7))
    assert one.results == two.results
    for t, r in zip(tasks, one.ordered(), strict=True):
        assert r == _direct(t.inputs["i"], t.seed)
    # a key names the function, the settings, the inputs and the seed
    variants = [("m:f", {"a": 1}, {"i": 1}, 0), ("m:g", {"a": 1}, {"i": 1}, 0),
                ("m:f", {"a": 2}, {"i": 1}, 0), ("m:f", {"a": 1}, {"i": 2}, 0),
                ("m:f", {"a": 1}, {"i": 1}, 1)]
    assert len({task_key(*v) for v in variants}) == 5
    assert canonical_json({"b": 0.1, "a": [1, 2]}) == '{"a":[1,2],"b":0.1}'


def test_resume_after_the_client_is_killed(tmp_path: Path) -> None:
    folder, gate = tmp_path / "camp", tmp_path / "gate"
    proc = start_script(folder, 8, "--jobs", "2", "--gated-from", "3", "--gate", str(gate))
    try:
        poll(lambda: len(records(folder)) >= 3 if (folder / "tasks").is_dir() else False,
             "3 results on disk")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert len(records(folder)) == 3
    # an unfinished campaign is nobody else's output: the plain contract refuses it
    with pytest.raises(OutputRefused):
        claim_output(folder, command="test-campaign")
    gate.write_text("open\n")
    done = run_script(folder, 8, "--jobs", "2", "--gated-from", "3", "--gate", str(gate))
    assert done.returncode == 0, done.stderr
    assert "reused 3 computed 5 failed 0" in done.stderr
    assert "8 tasks, 3 reused" in done.stderr
    # complete now: the folder is the command's own output under the plain contract
    assert claim_output(folder, command="test-campaign").state == "ours"
    settings = {"scale": 1.5, "gate": str(gate)}
    got = {json.loads(b)["inputs"]["i"]: json.loads(b)["result"] for b in records(folder).values()}
    for i in range(8):
        inp = {"i": i} if i < 3 else {"i": i, "gated": True}
        assert got[i] == json.loads(json.dumps(work(inp, settings, 100 + i), default=list))
    again = run_script(folder, 8, "--jobs", "2", "--gated-from", "3", "--gate", str(gate))
    assert again.returncode == 0 and "reused 8 computed 0" in again.stderr


def test_a_worker_process_killed_mid_task_is_retried(tmp_path: Path) -> None:
    marker = tmp_path / "died"
    tasks = [*_tasks(4), Task(inputs={"i": 4, "die_once": str(marker)}, seed=104)]
    res = run_campaign(work, tasks, SETTINGS, jobs=2)
    assert marker.exists()  # the worker did die
    assert res.ok and len(res.results) == 5
    assert res.ordered()[4] == json.loads(json.dumps(
        work({"i": 4, "die_once": str(marker)}, SETTINGS, 104), default=list))


def test_a_task_that_always_kills_its_worker_fails_after_three_attempts() -> None:
    tasks = [*_tasks(5), Task(inputs={"i": 5, "always_die": True}, seed=105)]
    res = run_campaign(work, tasks, SETTINGS, jobs=2)
    assert [f.inputs for f in res.failures] == [{"i": 5, "always_die": True}]
    assert res.failures[0].attempts == 3 and "worker process died" in res.failures[0].error
    assert sorted(res.results[k]["i"] for k in res.results) == [0, 1, 2, 3, 4]  # the rest


def test_a_raising_task_is_reported_and_the_campaign_goes_on(tmp_path: Path) -> None:
    folder = tmp_path / "camp"
    out = run_script(folder, 6, "--jobs", "2", "--raise-at", "2")
    assert out.returncode == 1, out.stderr
    lines = out.stderr.splitlines()
    assert any("task failed: inputs" in ln and '"i":2' in ln and "refuses its input" in ln
               for ln in lines)
    assert lines[-1].startswith("exo-codmp test-campaign: failed (1 of 6 tasks failed")
    assert lines[-1].endswith("[exit 1]")
    assert len(records(folder)) == 5  # every other task finished
    # the rerun (the input fixed) computes only the failed one
    fixed = run_script(folder, 6, "--jobs", "2")
    assert fixed.returncode == 0 and "reused 5 computed 1 failed 0" in fixed.stderr


def test_campaign_exit_is_zero_without_failures() -> None:
    res = run_campaign(work, _tasks(2), SETTINGS)
    assert campaign_exit("x", res, file=sys.stderr) == 0


def test_a_foreign_or_changed_folder_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "camp"
    gate = tmp_path / "gate"
    proc = start_script(folder, 5, "--jobs", "2", "--gated-from", "2", "--gate", str(gate))
    try:
        poll(lambda: len(records(folder)) >= 2 if (folder / "tasks").is_dir() else False,
             "2 results on disk")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    # another command never takes it
    with pytest.raises(OutputRefused):
        CampaignFolder.open(folder, command="sweep")
    # a user's file among the results: not ours any more
    (folder / "tasks" / "NOTES.txt").write_text("mine\n")
    with pytest.raises(OutputRefused):
        CampaignFolder.open(folder, command="test-campaign")
    os.unlink(folder / "tasks" / "NOTES.txt")
    # an edited result (its key no longer matches its inputs) is not ours either
    name, data = next(iter(records(folder).items()))
    doc = json.loads(data)
    doc["inputs"]["i"] = 99
    (folder / "tasks" / name).write_text(json.dumps(doc))
    with pytest.raises(OutputRefused):
        CampaignFolder.open(folder, command="test-campaign")
    assert (folder / "tasks" / name).exists()  # refused, nothing deleted
    # a plain folder of the user's
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "a.txt").write_text("x")
    with pytest.raises(OutputRefused):
        CampaignFolder.open(mine, command="test-campaign")


def test_without_the_extra_scheduler_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(InputError, match=r"pip install \"exo_codmp\[cluster\]\""):
        run_campaign(work, _tasks(1), SETTINGS, scheduler="tcp://127.0.0.1:8786")


def test_the_local_path_never_imports_dask() -> None:
    import subprocess

    code = ("import sys; from exo_codmp.campaign import run_campaign, Task; "
            "from campaign_tasks import work; "
            "run_campaign(work, [Task({'i': 1})], {'scale': 1.0}, jobs=2); "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    from campaign_helpers import script_env  # type: ignore[import-not-found]

    out = subprocess.run([sys.executable, "-c", code], env=script_env(), capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr


def test_one_campaign_at_a_time_in_a_folder(tmp_path: Path) -> None:
    folder, gate = tmp_path / "camp", tmp_path / "gate"
    proc = start_script(folder, 4, "--jobs", "2", "--gated-from", "1", "--gate", str(gate))
    try:
        poll(lambda: len(records(folder)) >= 1 if (folder / "tasks").is_dir() else False,
             "1 result on disk")
        second = CampaignFolder.open(folder, command="test-campaign")
        with pytest.raises(InputError, match="another campaign is running in this folder"):
            run_campaign(work, _tasks(4), SETTINGS, folder=second)
        assert len(records(folder)) == 1  # the second one changed nothing
    finally:
        gate.write_text("open\n")
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert len(records(folder)) == 4
