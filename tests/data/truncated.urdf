<?xml version="1.0"?>
<robot name="truncated">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/>
