# The paper's three robots (Table II), each bound to its VDA 5050 vehicle socm/r1..r3:
# the input of socm vda credentials (see README.md here).
robots:
- name: 'Robot #1'
  capabilities:
  - Infrared
  - Camera
  - Pan-tilt
  - Battery >3h
  - Land
  vda:
    manufacturer: socm
    serialNumber: r1
- name: 'Robot #2'
  capabilities:
  - Ultrasonic
  - Camera
  - Arm
  - Mobile
  - Land
  vda:
    manufacturer: socm
    serialNumber: r2
- name: 'Robot #3'
  capabilities:
  - Ultrasonic
  - Deploy O2
  - Fast
  - Aquatic
  vda:
    manufacturer: socm
    serialNumber: r3
