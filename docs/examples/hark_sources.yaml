header:
  seq: 1
  stamp:
    secs: 1700000000
    nsecs: 500000000
  frame_id: ''
count: 12
exist_src_num: 1
src:
  -
    id: 3
    power: 28.5
    x: 0.906
    y: 0.423
    z: 0.0
    azimuth: 25.0
    elevation: 0.0
---
header:
  seq: 2
  stamp:
    secs: 1700000000
    nsecs: 600000000
  frame_id: ''
count: 13
exist_src_num: 0
src: []
---
