"""``socm vda credentials``: a Mosquitto setup for the vehicles a model, a scenario or a
fleet file binds to its robots (the broker itself: tests/service/vda/test_vda_security.py)."""

from __future__ import annotations

import json
import shutil
import stat
from pathlib import Path

import pytest
import yaml
from cli_helpers import error_line, run

from socm import load_scenario
from socm.service.vda import credentials

SERIALS = {"Robot #1": "r1", "Robot #2": "r2", "Robot #3": "r3"}
FILES = ["acl", "master.password", "mosquitto.conf", "passwords", "vehicles/socm/r1.password",
         "vehicles/socm/r2.password", "vehicles/socm/r3.password"]


def bound(data: dict) -> dict:
    """The paper's scenario data, its robots bound to vehicles socm/r1..r3."""
    for robot in data["robots"]:
        robot["vda"] = {"manufacturer": "socm", "serialNumber": SERIALS[robot["name"]]}
    return data


@pytest.fixture
def scenario_file(cwd):
    path = cwd / "paper-vda.yaml"
    path.write_text(yaml.safe_dump(bound(load_scenario("paper").to_data())))
    return path


def written(root) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_writes_the_broker_s_files_and_each_vehicle_s_password(cwd, capsys, scenario_file):
    code, out, err = run(capsys, "vda", "credentials", scenario_file, "--out", "broker")
    assert code == 0, err
    root = cwd / "broker"
    assert written(root) == FILES
    for name in FILES:
        assert mode(root / name) == (0o644 if name == "mosquitto.conf" else 0o600), name
        assert f"wrote broker/{name}" in out
    assert mode(root) == 0o700 and mode(root / "vehicles") == 0o700
    acl = (root / "acl").read_text()
    assert "user socm\ntopic read uagv/v2/+/+/state\n" in acl
    assert ("user socm/r2\ntopic write uagv/v2/socm/r2/state\n" in acl
            and "topic read uagv/v2/socm/r2/order\n" in acl)
    assert "# vehicle socm/r2 (robot Robot #2)" in acl
    conf = (root / "mosquitto.conf").read_text()
    for line in ("allow_anonymous false", f"password_file {root / 'passwords'}",
                 f"acl_file {root / 'acl'}", "listener 1883", "persistence false"):
        assert f"\n{line}\n" in conf, line
    passwords = dict(line.split(":", 1) for line in (root / "passwords").read_text().split())
    assert list(passwords) == ["socm", "socm/r1", "socm/r2", "socm/r3"]
    own = {u: (root / f).read_text().strip() for u, f in
           [("socm", "master.password")] + [(f"socm/{s}", f"vehicles/socm/{s}.password")
                                             for s in ("r1", "r2", "r3")]}
    assert len(set(own.values())) == 4 and all(len(p) >= 32 for p in own.values())
    if shutil.which("mosquitto_passwd"):  # hashed by Mosquitto's own tool
        assert all(h.startswith("$") and h not in own.values() for h in passwords.values())
        assert err == ""
    else:
        assert passwords == own
        assert "mosquitto_passwd -U" in err
    assert "socm/r2 (robot Robot #2)  password in broker/vehicles/socm/r2.password" in out
    assert "--mqtt-username socm --mqtt-password-file broker/master.password" in out


def test_a_model_file_and_a_fleet_file_name_their_vehicles(cwd, capsys, paper, scenario_file):
    model = cwd / "paper-vda.npz"
    paper.with_robots(bound(paper.scenario_.to_data())["robots"]).save(model)
    fleet = cwd / "fleet.json"
    robots = bound(load_scenario("paper").to_data())["robots"][:2]
    fleet.write_text(json.dumps({"robots": robots}))
    for source, out, users in ((model, "m", ["socm/r1", "socm/r2", "socm/r3"]),
                               (fleet, "f", ["socm/r1", "socm/r2"])):
        code, _, err = run(capsys, "vda", "credentials", source, "--out", out, "--no-hash",
                           "--interface", "plant7", "--master-user", "fleet-master")
        assert code == 0, err
        assert "holds the passwords unhashed: run mosquitto_passwd -U" in err
        lines = (cwd / out / "passwords").read_text().splitlines()
        assert [line.split(":")[0] for line in lines] == ["fleet-master", *users]
        acl = (cwd / out / "acl").read_text()
        assert "user fleet-master\ntopic read plant7/v2/+/+/state" in acl
        assert "topic read plant7/v2/socm/r1/instantActions" in acl


def test_never_overwrites_without_force(cwd, capsys, scenario_file):
    assert run(capsys, "vda", "credentials", scenario_file, "--out", "b")[0] == 0
    before = {name: (cwd / "b" / name).read_text() for name in FILES}
    code, out, err = run(capsys, "vda", "credentials", scenario_file, "--out", "b")
    assert code == 2 and out == ""
    assert error_line(err) == ("socm: error: b: passwords, acl, mosquitto.conf, "
                               "master.password ... exist (--force replaces them)")
    assert {name: (cwd / "b" / name).read_text() for name in FILES} == before
    # one file of a vehicle is enough to refuse, and nothing else is written
    shutil.rmtree(cwd / "b")
    (cwd / "b" / "vehicles" / "socm").mkdir(parents=True)
    (cwd / "b" / "vehicles" / "socm" / "r3.password").write_text("mine\n")
    code, _, err = run(capsys, "vda", "credentials", scenario_file, "--out", "b")
    assert code == 2
    assert error_line(err) == ("socm: error: b: vehicles/socm/r3.password exists (--force "
                               "replaces them)")
    assert written(cwd / "b") == ["vehicles/socm/r3.password"]
    code, _, err = run(capsys, "vda", "credentials", scenario_file, "--out", "b", "--force")
    assert code == 0, err
    assert written(cwd / "b") == FILES
    assert (cwd / "b" / "vehicles" / "socm" / "r3.password").read_text() != "mine\n"
    assert not [p for p in (cwd / "b").iterdir() if p.name.startswith(".")]  # no staging left


def test_the_broker_s_directory_and_port_go_into_the_configuration(cwd, capsys,
                                                                   scenario_file):
    code, out, err = run(capsys, "vda", "credentials", scenario_file, "--out", "b",
                         "--broker-dir", "/etc/mosquitto/socm", "--port", "1884")
    assert code == 0, err
    conf = (cwd / "b" / "mosquitto.conf").read_text()
    assert "\npassword_file /etc/mosquitto/socm/passwords\n" in conf
    assert "\nacl_file /etc/mosquitto/socm/acl\n" in conf and "\nlistener 1884\n" in conf
    assert "start the broker: mosquitto -c /etc/mosquitto/socm/mosquitto.conf" in out


def _no_vehicle(cwd):
    path = cwd / "paper.yaml"
    path.write_text(yaml.safe_dump(load_scenario("paper").to_data()))
    return path


def _serial(robot: int, serial: str, name: str):
    """A maker of the paper's fleet file, robot ``robot`` bound to vehicle ``serial``."""
    def make(cwd):
        data = bound(load_scenario("paper").to_data())
        data["robots"][robot]["vda"]["serialNumber"] = serial
        path = cwd / name
        path.write_text(yaml.safe_dump(data))
        return path
    return make


_twice = _serial(2, "r1", "twice.yaml")
_bad_serial = _serial(1, "r/2", "bad.yaml")


@pytest.mark.parametrize(("make", "args", "message"), [
    (_no_vehicle, (), "socm: error: paper.yaml: robots: no robot is bound to a vehicle: give "
                      "the vehicles' robots 'vda: {manufacturer: ..., serialNumber: ...}'"),
    (_twice, (), "socm: error: twice.yaml: robots[2].vda: vehicle socm/r1 is given twice "
                 "(first for Robot #1)"),
    (_bad_serial, (), "socm: error: bad.yaml: robots[1].vda.serialNumber: string should "
                      "match pattern '^[A-Za-z0-9_.:-]+$' (got 'r/2')"),
    (lambda cwd: cwd / "missing.yaml", (), "socm: error: missing.yaml: no such file"),
    (lambda cwd: cwd / "model.txt", (),
     "socm: error: model.txt: unsupported file type '.txt': a model (.npz), or a scenario or "
     "fleet file (.yaml, .yml, .json)"),
    (None, ("--interface", "uagv/x"),
     "socm: error: --interface: an interface name 'uagv/x' is not a VDA 5050 topic level: 1 "
     "to 100 of A-Z a-z 0-9 _ . : - (an MQTT topic level cannot hold + # /)"),
    (None, ("--interface", "#"), "socm: error: --interface: an interface name '#' is not"),
    (None, ("--master-user", "socm:admin"),
     "socm: error: --master-user: the master control's user name 'socm:admin' must be 1 to "
     "100 of A-Z a-z 0-9 _ . @ - (no ':', which Mosquitto's password file cannot hold, and "
     "no '/', which vehicles' names hold)"),
    (None, ("--port", "0"), "socm vda credentials: error: Invalid value for '--port'"),
])
def test_bad_input_is_one_clear_line_and_exit_2(cwd, capsys, scenario_file, make, args,
                                               message):
    source = scenario_file if make is None else make(cwd)
    code, out, err = run(capsys, "vda", "credentials", source.name, "--out", "b", *args)
    assert code == 2 and out == ""
    assert error_line(err).startswith(message), err
    assert not (cwd / "b").exists()


def test_a_failing_mosquitto_passwd_writes_nothing(cwd, capsys, scenario_file, monkeypatch):
    monkeypatch.setattr(credentials, "mosquitto_passwd", lambda: "/bin/false")
    code, out, err = run(capsys, "vda", "credentials", scenario_file, "--out", "b")
    assert code == 2
    assert error_line(err).startswith("socm: error: ") and "/bin/false -U failed" in err
    assert written(cwd / "b") == []


def test_the_example_is_what_the_command_writes(cwd, capsys):
    example = Path(__file__).resolve().parents[2] / "examples" / "mosquitto"
    code, _, err = run(capsys, "vda", "credentials", example / "paper-fleet.yaml", "--out",
                       "b", "--broker-dir", "/etc/mosquitto/socm")
    assert code == 0, err
    for name in ("acl", "mosquitto.conf"):
        assert (cwd / "b" / name).read_text() == (example / name).read_text(), name
    assert sorted(p.name for p in example.iterdir()) == ["README.md", "acl", "mosquitto.conf",
                                                          "paper-fleet.yaml"]  # no secret
