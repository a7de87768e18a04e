"""The VDA 5050 transport: the fleet as a VDA 5050 master control over MQTT (issue 19).

:mod:`~socm.service.vda.messages` holds the protocol's messages (versions 2.0.0 and
2.1.0, topic level ``v2``): pydantic models of ``order``, ``instantActions``,
``state``, ``connection``, ``visualization`` and ``factsheet``, reading an AGV's
payload safely (:func:`~socm.service.vda.messages.parse`) and writing the master
control's for the version an AGV speaks (:func:`~socm.service.vda.messages.dump`).
The transport imports no HTTP stack (FastAPI, starlette, uvicorn).
"""
