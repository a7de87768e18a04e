# Onboarding vehicles that no robot is bound to: `socm serve MODEL --mqtt URL
# --vda-capabilities examples/vda/capabilities.yaml`. Each rule names one thing a
# vehicle's factsheet says (`when`) and the model's features it then has (`give`);
# a vehicle gets every feature of every rule that holds. These rules are for the
# paper's model (its features) and the virtual AGVs of tests/service/vda/agvs.
rules:
  - when: {actionType: pick}              # protocolFeatures.agvActions[].actionType
    give: [Arm]
  - when: {navigationType: AUTONOMOUS}    # typeSpecification.navigationTypes[]
    give: [Mobile, Land]
  - when: {agvClass: CARRIER}             # typeSpecification.agvClass
    give: [Camera, Ultrasonic]
  - when: {loadType: EPAL}                # loadSpecification.loadSets[].loadType
    give: {Battery >3h: 0.5}
  - when: {speedMax: {at_least: 1.5}}     # physicalParameters.speedMax, m/s
    give: [Fast]
