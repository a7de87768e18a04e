"""A Mosquitto broker that lets each VDA 5050 vehicle speak only for itself
(``socm vda credentials``): users, random passwords and an ACL for a fleet.

Every client logs in. A vehicle's user may

- publish only its own ``INTERFACE/v2/MANUFACTURER/SERIAL/{state,connection,factsheet,
  visualization}`` (its last will is its ``connection``, so that is allowed too), and
- receive only its own ``.../order`` and ``.../instantActions``;

the master control's user (socm's, ``socm`` by default) may receive every vehicle's
``state``, ``connection`` and ``factsheet`` (``INTERFACE/v2/+/+/...``: socm subscribes
with wildcards, and a vehicle that the capability rules onboard has a topic of its
own) and publish every vehicle's ``order`` and ``instantActions``. Nothing else is
allowed: no anonymous client, no other topic, no vehicle reading another's messages or
writing socm's.

The ACL names each user and each topic on a line of its own (``user NAME`` /
``topic read|write TOPIC``), never Mosquitto's ``pattern`` with ``%u``: the lines say
exactly what each vehicle may do, and a user name is never spliced into a topic.

A vehicle's user name is ``MANUFACTURER/SERIAL``, as its topics are (neither part holds a
``/``, so two vehicles never share a name); a ``:`` (which VDA 5050 allows in both and
Mosquitto's password file cannot hold: it separates name and password) is written
``%3A``. Passwords are random (:func:`secrets.token_urlsafe`, 192 bits), one per user.

The password file is hashed by Mosquitto's own ``mosquitto_passwd -U`` when that tool is
on this machine (the format is then the broker's own); without it the file holds
``name:password`` lines, for ``mosquitto_passwd -U FILE`` on the broker's machine before
the broker starts (Mosquitto 2 reads only hashed password files).
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ...core.errors import InputError, Loc, OutputError, ScenarioError, describe_value
from ...io.outputs import _signals_held

__all__ = ["MASTER_READS", "MASTER_WRITES", "VEHICLE_READS", "VEHICLE_WRITES", "Credentials",
           "Vehicle", "acl_text", "check_interface", "check_master_user", "hash_password_file",
           "mosquitto_passwd", "vehicle_user", "vehicles_of", "write_credentials"]

#: The topics a vehicle publishes and those it receives (VDA 5050 2.x, section 6.1) ...
VEHICLE_WRITES = ("state", "connection", "factsheet", "visualization")
VEHICLE_READS = ("order", "instantActions")
#: ... and what the master control (socm) receives and publishes, for every vehicle.
MASTER_READS = ("state", "connection", "factsheet")
MASTER_WRITES = VEHICLE_READS

#: A topic level socm writes into the ACL: VDA 5050's characters (section 6.3), so never
#: an MQTT wildcard (``+``, ``#``), a level separator (``/``) or a blank.
_LEVEL = re.compile(r"[A-Za-z0-9_.:-]{1,100}")
#: socm's own user name: no ``:`` (the password file's separator), no ``/`` (a vehicle's).
_MASTER = re.compile(r"[A-Za-z0-9_.@-]{1,100}")
#: Files the broker reads, and each vehicle's password.
PASSWORDS, ACL, CONF, MASTER_PASSWORD, VEHICLES = (
    "passwords", "acl", "mosquitto.conf", "master.password", "vehicles")


def _level(value: object, what: str, loc: Loc, source: str | None = None) -> str:
    if not isinstance(value, str):
        raise InputError(f"{what} must be a string, got {describe_value(value)}", loc, source,
                         code="wrong_type")
    if not _LEVEL.fullmatch(value):
        raise InputError(f"{what} {describe_value(value)} is not a VDA 5050 topic level: 1 to "
                         "100 of A-Z a-z 0-9 _ . : - (an MQTT topic level cannot hold + # /)",
                         loc, source, code="invalid_name")
    return value


def check_interface(value: object, loc: Loc = ("interface",)) -> str:
    """The topics' ``interfaceName``, or an :class:`InputError` at ``loc``."""
    return _level(value, "an interface name", loc)


def check_master_user(value: object, loc: Loc = ("master_user",)) -> str:
    """socm's MQTT user name, or an :class:`InputError` at ``loc``."""
    if not isinstance(value, str) or not _MASTER.fullmatch(value):
        raise InputError(f"the master control's user name {describe_value(value)} must be 1 "
                         "to 100 of A-Z a-z 0-9 _ . @ - (no ':', which Mosquitto's password "
                         "file cannot hold, and no '/', which vehicles' names hold)", loc,
                         code="invalid_name")
    return value


def vehicle_user(manufacturer: str, serial_number: str) -> str:
    """A vehicle's MQTT user name: ``MANUFACTURER/SERIAL``, a ``:`` written ``%3A``."""
    return f"{manufacturer}/{serial_number}".replace(":", "%3A")


@dataclass(frozen=True)
class Vehicle:
    """One vehicle of the fleet (``robot``: the robot bound to it, for the comments)."""

    manufacturer: str
    serial_number: str
    robot: str | None = None

    @property
    def user(self) -> str:
        return vehicle_user(self.manufacturer, self.serial_number)

    @property
    def key(self) -> str:
        """``MANUFACTURER/SERIAL``: its topics' middle levels."""
        return f"{self.manufacturer}/{self.serial_number}"

    @property
    def password_file(self) -> str:
        """Its password's file, relative to the output directory."""
        return f"{VEHICLES}/{self.manufacturer}/{self.serial_number}.password"


def _vehicles(vehicles: Iterable[Vehicle | tuple[str, str]], source: str | None = None,
              locs: Sequence[Loc] | None = None) -> list[Vehicle]:
    """``vehicles`` checked: valid topic levels, none twice, at least one."""
    out: list[Vehicle] = []
    seen: dict[tuple[str, str], int] = {}
    for i, v in enumerate(vehicles):
        loc: Loc = locs[i] if locs is not None else ("vehicles", i)
        if not isinstance(v, Vehicle):
            if not isinstance(v, tuple | list) or len(v) != 2:
                raise InputError(f"a vehicle is a (manufacturer, serialNumber) pair, got "
                                 f"{describe_value(v)}", loc, source, code="wrong_type")
            v = Vehicle(*v)
        _level(v.manufacturer, "a manufacturer", loc + ("manufacturer",), source)
        _level(v.serial_number, "a serial number", loc + ("serialNumber",), source)
        if v.manufacturer in (".", ".."):  # a directory of the vehicles' password files
            raise InputError(f"a manufacturer {v.manufacturer!r} cannot name a directory",
                             loc + ("manufacturer",), source, code="invalid_name")
        first = seen.setdefault((v.manufacturer, v.serial_number), i)
        if first != i:
            where = out[first].robot or f"vehicles[{first}]"
            raise InputError(f"vehicle {v.key} is given twice (first for {where})", loc,
                             source, code="duplicate_name")
        out.append(v)
    if not out:
        raise InputError("no vehicles: a broker for none would let no vehicle in", (), source,
                         code="empty")
    return out


def vehicles_of(path: str | Path) -> list[Vehicle]:
    """The vehicles bound to robots (``vda: {manufacturer, serialNumber}``) in a model
    file (``.npz``), a scenario file or a fleet file (``.yaml``, ``.yml``, ``.json``: a
    list under ``robots:``); an :class:`InputError` when none is bound."""
    from ...core.scenario import Robot, validate_robots, validate_scenario
    from ...io import load_model, read_data

    path = Path(path)
    robots: list[Robot]
    if path.suffix.lower() not in (".npz", ".yaml", ".yml", ".json"):
        raise InputError(f"unsupported file type '{path.suffix or path.name}': a model "
                         "(.npz), or a scenario or fleet file (.yaml, .yml, .json)", (),
                         str(path), code="unsupported_file_type")
    if path.suffix.lower() == ".npz":
        robots = list(load_model(path).scenario_.robots)
    else:
        try:
            data = read_data(path, builtins=False)
        except InputError as exc:
            raise exc.located(str(path)) from None
        if isinstance(data, dict) and set(data) == {"robots"}:  # a fleet file
            try:  # its capabilities may name any feature: only the vehicles matter here
                robots = validate_robots(data["robots"], _capability_names(data["robots"]))
            except InputError as exc:
                raise exc.located(str(path)) from None
        else:
            robots = list(validate_scenario(data, str(path)).robots)
    bound = [(i, r) for i, r in enumerate(robots) if r.vda is not None]
    if not bound:
        raise ScenarioError("no robot is bound to a vehicle: give the vehicles' robots "
                            "'vda: {manufacturer: ..., serialNumber: ...}'", ("robots",),
                            str(path), code="empty")
    return _vehicles([Vehicle(r.vda.manufacturer, r.vda.serialNumber, r.name)
                      for _, r in bound if r.vda is not None], str(path),
                     [("robots", i, "vda") for i, _ in bound])


def _capability_names(robots: object) -> list[str]:
    names: set[str] = set()
    if isinstance(robots, list):
        for r in robots:
            capabilities = r.get("capabilities") if isinstance(r, dict) else None
            if isinstance(capabilities, dict | list):
                names.update(c for c in capabilities if isinstance(c, str))
    return sorted(names)


def _comment(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)


def acl_text(vehicles: Iterable[Vehicle | tuple[str, str]], *, interface: str = "uagv",
             master_user: str = "socm") -> str:
    """The ACL file (Mosquitto's ``acl_file``) of the module's rules for ``vehicles``
    (:class:`Vehicle` or ``(manufacturer, serialNumber)`` pairs)."""
    fleet = _vehicles(vehicles)
    interface = check_interface(interface)
    master_user = check_master_user(master_user)
    lines = [
        "# Mosquitto ACL for socm's VDA 5050 fleet (socm vda credentials).",
        "# Whatever a user is not given here, it may not do: the broker drops a publish",
        "# to another topic, and delivers no message of another topic to it.",
        "",
        f"# socm, the master control: every vehicle's {', '.join(MASTER_READS)} in,",
        f"# every vehicle's {' and '.join(MASTER_WRITES)} out.",
        f"user {master_user}",
        *(f"topic read {interface}/v2/+/+/{t}" for t in MASTER_READS),
        *(f"topic write {interface}/v2/+/+/{t}" for t in MASTER_WRITES),
    ]
    for v in fleet:
        lines += [
            "",
            f"# vehicle {v.key}" + (f" (robot {_comment(v.robot)})" if v.robot else "")
            + ": its own messages out, its own orders in.",
            f"user {v.user}",
            *(f"topic write {interface}/v2/{v.key}/{t}" for t in VEHICLE_WRITES),
            *(f"topic read {interface}/v2/{v.key}/{t}" for t in VEHICLE_READS),
        ]
    return "\n".join(lines) + "\n"


def mosquitto_passwd() -> str | None:
    """Mosquitto's ``mosquitto_passwd``, if this machine has it."""
    return shutil.which("mosquitto_passwd") or next(
        (p for p in ("/usr/bin/mosquitto_passwd", "/usr/local/bin/mosquitto_passwd")
         if os.access(p, os.X_OK)), None)


def hash_password_file(path: str | Path, tool: str | None = None) -> bool:
    """Hash a file of ``name:password`` lines in place with ``mosquitto_passwd -U``;
    False (the file as it was) when the tool is not here."""
    tool = tool or mosquitto_passwd()
    if tool is None:
        return False
    try:
        done = subprocess.run([tool, "-U", str(path)], capture_output=True, text=True,
                              timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise OutputError(f"{path}: {tool} -U failed: {exc}") from None
    if done.returncode != 0:
        why = " ".join((done.stderr or done.stdout).split()) or f"exit code {done.returncode}"
        raise OutputError(f"{path}: {tool} -U failed: {why}")
    return True


@dataclass
class Credentials:
    """A fleet's users and passwords, and the broker's files for them."""

    vehicles: list[Vehicle]
    interface: str = "uagv"
    master_user: str = "socm"
    passwords: dict[str, str] = field(default_factory=dict)  # user -> password

    @classmethod
    def generate(cls, vehicles: Iterable[Vehicle | tuple[str, str]], *,
                 interface: str = "uagv", master_user: str = "socm") -> Credentials:
        """New random passwords for socm's user and each vehicle's."""
        fleet = _vehicles(vehicles)
        users = [check_master_user(master_user), *(v.user for v in fleet)]
        return cls(fleet, check_interface(interface), master_user,
                   {u: secrets.token_urlsafe(24) for u in users})

    def acl(self) -> str:
        return acl_text(self.vehicles, interface=self.interface, master_user=self.master_user)

    def password_lines(self) -> str:
        """``name:password`` lines, as ``mosquitto_passwd -U`` takes them."""
        return "".join(f"{user}:{password}\n" for user, password in self.passwords.items())

    def mosquitto_conf(self, broker_dir: str | Path, port: int = 1883) -> str:
        """A ``mosquitto.conf`` that reads the password and ACL files from
        ``broker_dir`` (where they are on the broker's machine)."""
        if not 1 <= port <= 65535:
            raise InputError(f"a port is 1 to 65535, got {port}", ("port",),
                             code="out_of_range")
        where = Path(broker_dir)
        for name in (PASSWORDS, ACL):
            if any(c in str(where / name) for c in "\n\r\0"):
                raise InputError("the broker's directory holds a line break", ("broker_dir",),
                                 code="invalid_input")
        return "\n".join([
            "# Mosquitto for socm's VDA 5050 fleet (socm vda credentials).",
            f"# Start it:  mosquitto -c {where / CONF}",
            "# (as root, Mosquitto reads the files below as its 'mosquitto' user: that user",
            "# must own them, e.g. chown mosquitto: passwords acl)",
            "",
            "# Every listener takes only the users of the password file; each user may",
            "# publish and receive what the ACL gives it and nothing else.",
            "per_listener_settings false",
            "allow_anonymous false",
            f"password_file {where / PASSWORDS}",
            f"acl_file {where / ACL}",
            "",
            f"# Plain MQTT on port {port}, every address: passwords cross the network as they",
            "# are. Off a closed network, give the vehicles TLS (the three lines below) and",
            f"# keep the plain listener for socm on this machine (listener {port} 127.0.0.1:",
            "# socm serve --mqtt speaks plain MQTT).",
            f"listener {port}",
            "#listener 8883",
            "#certfile /etc/mosquitto/certs/broker.crt",
            "#keyfile /etc/mosquitto/certs/broker.key",
            "",
            "# Off: after a restart the vehicles publish their connection again and socm",
            "# asks each for its factsheet, so nothing is lost. To keep retained messages",
            "# over a restart instead: persistence true, and a persistence_location the",
            "# broker's user may write.",
            "persistence false",
            "",
            "# Small messages (orders, states) sent at once, not held by Nagle's rule for",
            "# the receiver's delayed acknowledgement (up to 40 ms each).",
            "set_tcp_nodelay true",
            "",
            "# Logins, refused ones too, are logged (log_type debug: each denied publish).",
            "log_dest stderr",
            "log_type error",
            "log_type warning",
            "log_type notice",
            "log_type information",
            "connection_messages true",
        ]) + "\n"


@dataclass(frozen=True)
class Written:
    """What :func:`write_credentials` wrote (paths in the output directory)."""

    files: list[Path]
    hashed: bool  # False: the password file holds plain passwords, for mosquitto_passwd -U


def write_credentials(credentials: Credentials, out_dir: str | Path, *,
                      broker_dir: str | Path | None = None, port: int = 1883,
                      force: bool = False, hash_passwords: bool = True) -> Written:
    """Write ``passwords`` (the broker's, hashed when ``mosquitto_passwd`` is here and
    ``hash_passwords``), ``acl``, ``mosquitto.conf`` (reading the two from
    ``broker_dir``, by default ``out_dir`` itself), ``master.password`` (socm's, for
    ``socm serve --mqtt-password-file``) and ``vehicles/MANUFACTURER/SERIAL.password``
    (each vehicle's own), every file but the configuration readable by its owner only.

    All or nothing: an existing file is an :class:`~socm.core.errors.OutputError`
    unless ``force`` (then it is replaced), and a failure writes none of them.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory")
    if not out.absolute().parent.is_dir():
        raise OutputError(f"{out}: parent directory '{out.absolute().parent}' does not exist")
    conf = credentials.mosquitto_conf(out.absolute() if broker_dir is None else broker_dir,
                                      port)
    files: dict[str, tuple[str, int]] = {
        PASSWORDS: (credentials.password_lines(), 0o600),
        ACL: (credentials.acl(), 0o600),
        CONF: (conf, 0o644),
        MASTER_PASSWORD: (credentials.passwords[credentials.master_user] + "\n", 0o600),
    }
    for v in credentials.vehicles:
        files[v.password_file] = (credentials.passwords[v.user] + "\n", 0o600)
    taken = [name for name in files if (out / name).exists() or (out / name).is_symlink()]
    if taken and not force:
        raise OutputError(f"{out}: {', '.join(taken[:4])}{' ...' if len(taken) > 4 else ''} "
                          f"exist{'s' if len(taken) == 1 else ''} (--force replaces them)")
    for name in taken:
        if (out / name).is_dir():
            raise OutputError(f"{out / name}: is a directory")
    with _signals_held():
        try:
            out.mkdir(mode=0o700, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=".socm-credentials-", dir=out))
        except OSError as exc:
            raise OutputError(f"{out}: cannot write here ({exc.strerror})") from None
    try:
        for name, (text, mode) in files.items():
            path = staging / name
            _mkdirs(staging, path.parent)
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.chmod(path, mode)  # whatever the umask
        hashed = hash_passwords and hash_password_file(staging / PASSWORDS)
        with _signals_held():
            for name in files:
                _mkdirs(out, (out / name).parent)
                os.replace(staging / name, out / name)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write here ({exc.strerror})") from None
    finally:
        with _signals_held():
            shutil.rmtree(staging, ignore_errors=True)
    return Written([out / name for name in files], hashed)


def _mkdirs(top: Path, directory: Path) -> None:
    """``directory`` and its parents below ``top``, each new one private (0700)."""
    for d in reversed([directory, *directory.parents]):
        if d != top and top in d.parents and not d.is_dir():
            d.mkdir(mode=0o700)
