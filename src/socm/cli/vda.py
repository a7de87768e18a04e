"""``socm vda credentials``: a Mosquitto broker's users, passwords and ACL for the
vehicles a model (or a scenario or fleet file) binds to its robots
(:mod:`socm.service.vda.credentials`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ._common import app, err, out

vda_app = typer.Typer(no_args_is_help=True, help="VDA 5050 vehicles over MQTT.")
app.add_typer(vda_app, name="vda")


@vda_app.command("credentials")
def credentials_cmd(
    source: Annotated[Path, typer.Argument(
        metavar="MODEL_OR_FLEET_FILE",
        help="A model (.npz), a scenario or a fleet file (.yaml, .yml, .json) whose robots "
             "are bound to vehicles (vda: {manufacturer, serialNumber}).")],
    out_dir: Annotated[Path, typer.Option("--out", metavar="DIR",
                                          help="Where to write the files.")],
    interface: Annotated[str, typer.Option(help="The topics' interfaceName (as socm serve "
                                                "--vda-interface).")] = "uagv",
    master_user: Annotated[str, typer.Option(help="socm's MQTT user (socm serve "
                                                  "--mqtt-username).")] = "socm",
    port: Annotated[int, typer.Option(min=1, max=65535, help="The broker's port.")] = 1883,
    broker_dir: Annotated[Path | None, typer.Option(
        help="Where the broker will read passwords and acl (written into mosquitto.conf); "
             "by default DIR itself.")] = None,
    hash_passwords: Annotated[bool, typer.Option(
        "--hash/--no-hash", help="Hash the password file with mosquitto_passwd -U, when "
                                 "it is installed.")] = True,
    force: Annotated[bool, typer.Option("--force", help="Replace files that exist.")
                     ] = False,
) -> None:
    """Write a Mosquitto setup where each vehicle may publish only its own state,
    connection, factsheet and visualization and receive only its own order and
    instantActions: DIR/passwords, DIR/acl, DIR/mosquitto.conf, DIR/master.password
    (socm's) and DIR/vehicles/MANUFACTURER/SERIAL.password (each vehicle's)."""
    from ..service.vda import credentials as vda

    vda.check_interface(interface, ("--interface",))  # errors located at the options
    vda.check_master_user(master_user, ("--master-user",))
    creds = vda.Credentials.generate(vda.vehicles_of(source), interface=interface,
                                     master_user=master_user)
    written = vda.write_credentials(creds, out_dir, broker_dir=broker_dir, port=port,
                                    force=force, hash_passwords=hash_passwords)
    for path in written.files:
        out.print(f"wrote {path}")
    out.print(f"{len(creds.vehicles)} vehicle(s); users:")
    out.print(f"  {creds.master_user} (the master control)  password in "
              f"{out_dir / vda.MASTER_PASSWORD}")
    for v in creds.vehicles:
        robot = f" (robot {v.robot})" if v.robot else ""
        out.print(f"  {v.user}{robot}  password in {out_dir / v.password_file}")
    passwords = out_dir / vda.PASSWORDS
    if not written.hashed:
        err.print(f"socm: warning: {passwords} holds the passwords unhashed"
                  + ("" if not hash_passwords else " (mosquitto_passwd is not installed)")
                  + f": run mosquitto_passwd -U {passwords} before the broker reads it")
    conf = (broker_dir or out_dir.absolute()) / vda.CONF
    out.print(f"start the broker: mosquitto -c {conf} (as root, Mosquitto reads its files "
              f"as user mosquitto: chown mosquitto: {passwords} {out_dir / vda.ACL})")
    out.print(f"start socm: socm serve MODEL --mqtt mqtt://HOST:{port} --vda-interface "
              f"{interface} --mqtt-username {creds.master_user} --mqtt-password-file "
              f"{out_dir / vda.MASTER_PASSWORD}")
