#!/usr/bin/env node
// Virtual VDA 5050 2.0.0 AGVs for socm's tests: one vda-5050-lib AgvController with the
// library's VirtualAgvAdapter per AGV, on the broker given on the command line.
//
//   node agvs.mjs --broker mqtt://127.0.0.1:1883 --interface uagv --agvs agvs.json
//
// The adapter is extended only to add action types (README.md, "agvs.json"): the extra
// types an AGV lists, and `failingAction`, which always ends FAILED. Everything else
// (orders, instant actions, validation, state, factsheet, connection) is the library's.
// Prints `online MANUFACTURER/SERIAL` per AGV once it is online and subscribed, runs
// until killed: SIGTERM or SIGINT disconnect cleanly (connection OFFLINE), SIGKILL
// leaves the broker to publish the last will (CONNECTIONBROKEN).

import { readFileSync } from "node:fs";
import { parseArgs } from "node:util";

import {
    ActionStatus,
    AgvController,
    ConnectionState,
    Topic,
    VirtualAgvAdapter,
} from "vda-5050-lib";

const VDA_VERSION = "2.0.0";
const ALL_SCOPES = ["instant", "node", "edge"];
const DEFAULT_DURATION_SECONDS = 1;

// Instant actions that the AgvController itself handles (not the adapter).
const CONTROLLER_ACTIONS = [
    { actionType: "cancelOrder", actionScopes: ["instant"] },
    { actionType: "factsheetRequest", actionScopes: ["instant"] },
    { actionType: "stateRequest", actionScopes: ["instant"] },
];

// The value types of the built-in actions' parameters, for the factsheet.
const PARAMETER_TYPES = {
    duration: "NUMBER",
    durationSeconds: "NUMBER",
    stationType: "STRING",
    loadType: "STRING",
    x: "NUMBER",
    y: "NUMBER",
    theta: "NUMBER",
    mapId: "STRING",
    lastNodeId: "STRING",
    lastNodeSequenceId: "INTEGER",
    orders: "ARRAY",
    reason: "STRING",
};
const OPTIONAL_PARAMETERS = new Set(["duration", "durationSeconds", "lastNodeSequenceId", "reason"]);

function fail(message) {
    console.error(`agvs: ${message}`);
    process.exit(2);
}

function isPlainObject(value) {
    return typeof value === "object" && value !== null && !Array.isArray(value);
}

function merge(base, extra) {
    const out = { ...base };
    for (const [key, value] of Object.entries(extra ?? {})) {
        out[key] = isPlainObject(value) && isPlainObject(out[key]) ? merge(out[key], value) : value;
    }
    return out;
}

function param(action, key) {
    return action.actionParameters?.find(p => p.key === key)?.value;
}

// An extra action type: RUNNING for `durationSeconds` (the action's parameter, else the
// type's default), then FINISHED, or FAILED when `fails`. Cancelable (ON_CANCEL: FAILED);
// as an edge action it ends with its edge (ON_TERMINATE).
function timedAction(actionType, actionScopes, seconds, fails, description) {
    const canceled = new Set();
    const ended = fails ? ActionStatus.Failed : ActionStatus.Finished;
    const failure = context => {
        if (canceled.has(context.action.actionId)) {
            return `${actionType} canceled`;
        }
        return param(context.action, "reason") ?? `${actionType} failed (as it always does)`;
    };
    return {
        actionType,
        actionScopes,
        actionDescription: description,
        actionParameterConstraints: {
            durationSeconds: value => value === undefined || (typeof value === "number" && value >= 0),
            ...(fails ? { reason: value => value === undefined || typeof value === "string" } : {}),
        },
        transitions: {
            ON_INIT: { next: ActionStatus.Running },
            ON_CANCEL: {
                linkedState: context => {
                    canceled.add(context.action.actionId);
                    return undefined;
                },
            },
            ON_TERMINATE: { next: ended },
            [ActionStatus.Running]: {
                durationTime: ["durationSeconds", seconds],
                next: ended,
                linkedState: context => {
                    canceled.delete(context.action.actionId); // an actionId used again
                    return undefined;
                },
            },
            [ActionStatus.Finished]: { resultDescription: () => `${actionType} finished` },
            [ActionStatus.Failed]: { resultDescription: failure, errorDescription: failure },
        },
    };
}

class HarnessAgvAdapter extends VirtualAgvAdapter {
    constructor(controller, adapterOptions, debug) {
        super(controller, adapterOptions, debug);
        const { agvId } = controller;
        const types = [...CONTROLLER_ACTIONS, ...this.actionDefinitions].map(d => d.actionType);
        const twice = types.filter((t, i) => types.indexOf(t) !== i);
        if (twice.length) {
            fail(`${agvId.serialNumber}: action types defined twice: ${twice}`);
        }
        this._factsheet = this.options.factsheetOf(this.actionDefinitions);
        // A factsheet the library's own validator refuses would fail at the first
        // factsheetRequest: refuse it now.
        try {
            controller.validateTopicObject(Topic.Factsheet, {
                headerId: 0, timestamp: new Date().toISOString(), version: VDA_VERSION,
                ...agvId, ...this._factsheet,
            }, VDA_VERSION);
        } catch (error) {
            fail(`${agvId.serialNumber}: invalid factsheet: ${error.message}`);
        }
    }

    get name() {
        return "HarnessAgvAdapter";
    }

    get actionDefinitions() {
        return [...super.actionDefinitions, ...this.options.extraActionDefinitions];
    }

    attach(context) {
        // The library's attach sets an empty factsheet, then calls `attached`, which
        // subscribes to order and instantActions and publishes the first state.
        super.attach({
            attached: async initialState => {
                this.controller.updateFactsheet(this._factsheet);
                await context.attached(initialState);
                this.options.onAttached?.();
            },
        });
    }
}

// Republishes connection ONLINE (retained) after each reconnect: the library publishes it
// only once, at start, and a broker without persistence forgets the retained message.
class HarnessAgvController extends AgvController {
    registerConnectionStateChange(callback) {
        super.registerConnectionStateChange((current, previous) => {
            if (current === "online" && previous !== "online" && this.isStarted) {
                this.publish(Topic.Connection, { connectionState: ConnectionState.Online },
                    { retainMessage: true })
                    .catch(error => console.error(`agvs: ONLINE after reconnect: ${error}`));
            }
            callback(current, previous);
        });
    }
}

function extraActionDefinitions(spec) {
    const entries = spec.actions ?? [];
    if (!Array.isArray(entries)) {
        fail(`${spec.serialNumber}: "actions" must be a list`);
    }
    const definitions = entries.map(entry => {
        const e = typeof entry === "string" ? { actionType: entry } : entry;
        if (!isPlainObject(e) || typeof e.actionType !== "string" || !e.actionType) {
            fail(`${spec.serialNumber}: an action is a type name or {actionType, ...}: ${JSON.stringify(entry)}`);
        }
        const scopes = e.actionScopes ?? ALL_SCOPES;
        if (!Array.isArray(scopes) || scopes.some(s => !ALL_SCOPES.includes(s))) {
            fail(`${spec.serialNumber}: actionScopes of ${e.actionType} must be of ${ALL_SCOPES}`);
        }
        return timedAction(e.actionType, scopes, e.durationSeconds ?? DEFAULT_DURATION_SECONDS,
            false, e.actionDescription);
    });
    definitions.push(timedAction("failingAction", ALL_SCOPES, DEFAULT_DURATION_SECONDS, true,
        "ends FAILED, with parameter reason (or a default) as its resultDescription"));
    return definitions;
}

function agvActions(definitions) {
    const scopes = s => (Array.isArray(s) ? s : [s]).map(x => x.toUpperCase());
    const fromDefinition = d => {
        const out = { actionType: d.actionType, actionScopes: scopes(d.actionScopes) };
        if (d.actionDescription) {
            out.actionDescription = d.actionDescription;
        }
        const keys = Object.keys(d.actionParameterConstraints ?? {});
        if (keys.length) {
            out.actionParameters = keys.map(key => ({
                key,
                valueDataType: PARAMETER_TYPES[key] ?? "STRING",
                isOptional: OPTIONAL_PARAMETERS.has(key),
            }));
        }
        return out;
    };
    return [...CONTROLLER_ACTIONS, ...definitions].map(fromDefinition);
}

function factsheetOf(spec, definitions, speed, options) {
    const base = {
        typeSpecification: {
            seriesName: "socm virtual AGV",
            seriesDescription: "vda-5050-lib VirtualAgvAdapter (socm test harness)",
            agvKinematic: "OMNI",
            agvClass: "CARRIER",
            maxLoadMass: 100,
            localizationTypes: ["NATURAL"],
            navigationTypes: ["AUTONOMOUS"],
        },
        physicalParameters: {
            speedMin: 0.01,
            speedMax: speed,
            accelerationMax: 1,
            decelerationMax: 1,
            heightMax: 1,
            width: 0.8,
            length: 1.2,
        },
        protocolLimits: {
            maxStringLens: {},
            maxArrayLens: {},
            timing: {
                minOrderInterval: 0,
                minStateInterval: 0,
                defaultStateInterval: options.stateInterval,
                visualizationInterval: options.visualizationInterval,
            },
        },
        protocolFeatures: { optionalParameters: [] },
        agvGeometry: {},
        loadSpecification: { loadPositions: [], loadSets: [{ setName: "DEFAULT", loadType: "EPAL" }] },
    };
    const factsheet = merge(base, spec.factsheet);
    // What the AGV can do is what its adapter defines: never taken from agvs.json.
    factsheet.protocolFeatures = { ...factsheet.protocolFeatures, agvActions: agvActions(definitions) };
    return factsheet;
}

function controllerFor(spec, options) {
    for (const key of ["manufacturer", "serialNumber"]) {
        if (typeof spec[key] !== "string" || !spec[key]) {
            fail(`each AGV needs a non-empty string ${key}: ${JSON.stringify(spec)}`);
        }
    }
    const position = spec.position;
    if (!isPlainObject(position) || typeof position.x !== "number" || typeof position.y !== "number"
        || typeof position.mapId !== "string") {
        fail(`${spec.serialNumber}: position must be {x, y, theta?, mapId}: ${JSON.stringify(position)}`);
    }
    const speed = spec.speed ?? 2;
    if (typeof speed !== "number" || speed <= 0) {
        fail(`${spec.serialNumber}: speed must be a positive number (m/s)`);
    }
    const definitions = extraActionDefinitions(spec);
    let onAttached;
    const attached = new Promise(resolve => (onAttached = resolve));
    const agvId = { manufacturer: spec.manufacturer, serialNumber: spec.serialNumber };
    const transport = { brokerUrl: options.broker };
    if (options.username !== undefined) {
        transport.username = options.username;
        transport.password = options.password;
    }
    const controller = new HarnessAgvController(
        agvId,
        { interfaceName: options.interface, transport, vdaVersion: VDA_VERSION },
        {
            agvAdapterType: HarnessAgvAdapter,
            publishStateInterval: options.stateInterval * 1000,
            publishVisualizationInterval: options.visualizationInterval * 1000,
        },
        {
            initialPosition: { theta: 0, lastNodeId: "", ...position },
            vehicleSpeed: speed,
            extraActionDefinitions: definitions,
            factsheetOf: all => factsheetOf(spec, all, speed, options),
            onAttached,
        },
    );
    return { controller, attached, name: `${spec.manufacturer}/${spec.serialNumber}` };
}

function parseOptions() {
    let values;
    try {
        ({ values } = parseArgs({
            options: {
                broker: { type: "string" },
                interface: { type: "string", default: "uagv" },
                agvs: { type: "string" },
                "state-interval": { type: "string", default: "30" },
                "visualization-interval": { type: "string", default: "1" },
                username: { type: "string" },
                password: { type: "string" },
            },
        }));
    } catch (error) {
        fail(error.message);
    }
    if (!values.broker || !values.agvs) {
        fail("usage: node agvs.mjs --broker mqtt://HOST:PORT [--interface uagv] --agvs agvs.json "
            + "[--state-interval SECONDS] [--visualization-interval SECONDS (0: none)] "
            + "[--username U --password P]");
    }
    const seconds = (name, min) => {
        const v = Number(values[name]);
        if (!Number.isFinite(v) || v < min) {
            fail(`--${name} must be a number >= ${min}`);
        }
        return v;
    };
    return {
        broker: values.broker,
        interface: values.interface,
        agvs: values.agvs,
        stateInterval: seconds("state-interval", 0.1),
        visualizationInterval: seconds("visualization-interval", 0),
        username: values.username,
        password: values.password,
    };
}

async function main() {
    const options = parseOptions();
    let specs;
    try {
        specs = JSON.parse(readFileSync(options.agvs, "utf8"));
    } catch (error) {
        fail(`cannot read ${options.agvs}: ${error.message}`);
    }
    if (!Array.isArray(specs) || specs.length === 0) {
        fail(`${options.agvs} must hold a non-empty list of AGVs`);
    }
    const agvs = specs.map(spec => controllerFor(spec, options));
    const names = new Set(agvs.map(a => a.name));
    if (names.size !== agvs.length) {
        fail("two AGVs have the same manufacturer and serialNumber");
    }

    let stopping = false;
    const stop = async () => {
        if (stopping) {
            return;
        }
        stopping = true;
        const timer = setTimeout(() => {
            console.error("agvs: stopping took too long");
            process.exit(1);
        }, 10000);
        const results = await Promise.allSettled(agvs.map(a => a.controller.stop()));
        clearTimeout(timer);
        for (const [i, r] of results.entries()) {
            console.log(r.status === "fulfilled" ? `offline ${agvs[i].name}`
                : `error ${agvs[i].name}: ${r.reason}`);
        }
        process.exit(results.every(r => r.status === "fulfilled") ? 0 : 1);
    };
    process.on("SIGTERM", () => stop());
    process.on("SIGINT", () => stop());

    await Promise.all(agvs.map(async a => {
        await a.controller.start();
        await a.attached;
        console.log(`online ${a.name}`);
    }));
}

main().catch(error => {
    console.error(`agvs: ${error?.stack ?? error}`);
    process.exit(1);
});
