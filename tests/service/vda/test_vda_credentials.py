"""socm.service.vda.credentials without a broker: the ACL's lines, the user names, the
checks of names, the passwords (the broker: test_vda_security.py)."""

from __future__ import annotations

import re

import pytest

from socm import InputError
from socm.service.vda import credentials
from socm.service.vda.credentials import Credentials, Vehicle, acl_text, write_credentials


def test_the_acl_gives_each_user_its_own_topics_and_nothing_else():
    text = acl_text([Vehicle("acme", "7", robot="Robot #7")], interface="plant",
                    master_user="master")
    rules = [line for line in text.splitlines() if line and not line.startswith("#")]
    assert rules == [
        "user master",
        "topic read plant/v2/+/+/state",
        "topic read plant/v2/+/+/connection",
        "topic read plant/v2/+/+/factsheet",
        "topic write plant/v2/+/+/order",
        "topic write plant/v2/+/+/instantActions",
        "user acme/7",
        "topic write plant/v2/acme/7/state",
        "topic write plant/v2/acme/7/connection",
        "topic write plant/v2/acme/7/factsheet",
        "topic write plant/v2/acme/7/visualization",
        "topic read plant/v2/acme/7/order",
        "topic read plant/v2/acme/7/instantActions",
    ]
    assert "# vehicle acme/7 (robot Robot #7)" in text
    assert "pattern" not in text and "readwrite" not in text


def test_a_user_name_is_the_vehicle_s_topic_path_a_colon_escaped():
    assert Vehicle("acme", "agv-1").user == "acme/agv-1"
    v = Vehicle("acme:eu", "AGV:1.2")
    assert v.user == "acme%3Aeu/AGV%3A1.2" and v.key == "acme:eu/AGV:1.2"
    text = acl_text([v])
    assert "user acme%3Aeu/AGV%3A1.2\ntopic write uagv/v2/acme:eu/AGV:1.2/state\n" in text


@pytest.mark.parametrize(("vehicles", "code", "loc", "message"), [
    ([("so+cm", "a")], "invalid_name", ("vehicles", 0, "manufacturer"),
     "a manufacturer 'so+cm' is not a VDA 5050 topic level"),
    ([("socm", "a"), ("socm", "b/c")], "invalid_name", ("vehicles", 1, "serialNumber"),
     "a serial number 'b/c' is not"),
    ([("socm", "#")], "invalid_name", ("vehicles", 0, "serialNumber"), "a serial number '#'"),
    ([("socm", "")], "invalid_name", ("vehicles", 0, "serialNumber"), "a serial number ''"),
    ([("socm", "a b")], "invalid_name", ("vehicles", 0, "serialNumber"), "a serial number"),
    ([("socm", "x" * 101)], "invalid_name", ("vehicles", 0, "serialNumber"), "a serial"),
    ([("..", "a")], "invalid_name", ("vehicles", 0, "manufacturer"),
     "a manufacturer '..' cannot name a directory"),
    ([("socm", 3)], "wrong_type", ("vehicles", 0, "serialNumber"), "a serial number must be"),
    (["socm/a"], "wrong_type", ("vehicles", 0), "a vehicle is a (manufacturer, serialNumber)"),
    ([("socm", "a"), Vehicle("socm", "a")], "duplicate_name", ("vehicles", 1),
     "vehicle socm/a is given twice (first for vehicles[0])"),
    ([], "empty", (), "no vehicles"),
])
def test_names_that_are_no_topic_level_are_refused(vehicles, code, loc, message):
    with pytest.raises(InputError) as info:
        acl_text(vehicles)
    assert (info.value.code, info.value.loc) == (code, loc)
    assert info.value.message.startswith(message)


@pytest.mark.parametrize(("options", "loc"), [
    ({"interface": "uagv/v3"}, ("interface",)), ({"interface": "+"}, ("interface",)),
    ({"master_user": "socm:1"}, ("master_user",)), ({"master_user": "a/b"}, ("master_user",)),
    ({"master_user": "so cm"}, ("master_user",)), ({"master_user": ""}, ("master_user",)),
])
def test_the_interface_and_socm_s_user_are_checked(options, loc):
    for make in (acl_text, Credentials.generate):
        with pytest.raises(InputError) as info:
            make([("socm", "a")], **options)
        assert info.value.loc == loc and info.value.code == "invalid_name"


def test_every_user_gets_a_long_random_password_of_its_own():
    creds = Credentials.generate([("socm", f"r{i}") for i in range(20)])
    assert list(creds.passwords) == ["socm", *(f"socm/r{i}" for i in range(20))]
    assert len(set(creds.passwords.values())) == 21
    assert all(re.fullmatch(r"[A-Za-z0-9_-]{32}", p) for p in creds.passwords.values())
    assert Credentials.generate([("socm", "r0")]).passwords["socm"] != creds.passwords["socm"]
    assert creds.password_lines().splitlines()[1] == f"socm/r0:{creds.passwords['socm/r0']}"


def test_without_mosquitto_passwd_the_password_file_is_plain(tmp_path, monkeypatch):
    monkeypatch.setattr(credentials, "mosquitto_passwd", lambda: None)
    creds = Credentials.generate([("socm", "a")])
    done = write_credentials(creds, tmp_path / "out")
    assert not done.hashed
    assert (tmp_path / "out" / "passwords").read_text() == creds.password_lines()
    assert (tmp_path / "out" / "vehicles" / "socm" / "a.password").read_text() == \
        creds.passwords["socm/a"] + "\n"
