<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="positions" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.500000;0.500000" count="2">
     <DockArea name="joint1 position [rad]: q = data[2], yd = data[6]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/tde_controller/state/data[2]" color="#1f77b4"/>
       <curve name="/tde_controller/state/data[6]" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="joint2 position [rad]: q = data[3], yd = data[7]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/tde_controller/state/data[3]" color="#1f77b4"/>
       <curve name="/tde_controller/state/data[7]" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="torques" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.500000;0.500000" count="2">
     <DockArea name="joint1 torque [N m]: tau_cmd = data[12], u = data[14], effort_min = data[32], effort_max = data[34]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/tde_controller/state/data[12]" color="#1f77b4"/>
       <curve name="/tde_controller/state/data[14]" color="#2ca02c"/>
       <curve name="/tde_controller/state/data[32]" color="#d62728"/>
       <curve name="/tde_controller/state/data[34]" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="joint2 torque [N m]: tau_cmd = data[13], u = data[15], effort_min = data[33], effort_max = data[35]">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/tde_controller/state/data[13]" color="#1f77b4"/>
       <curve name="/tde_controller/state/data[15]" color="#2ca02c"/>
       <curve name="/tde_controller/state/data[33]" color="#d62728"/>
       <curve name="/tde_controller/state/data[35]" color="#d62728"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <Tab tab_name="diagnostics" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.333333;0.333333;0.333333" count="3">
     <DockArea name="controller diagnostic level (0 OK, 1 WARN, 2 ERROR)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/diagnostics/joint1,joint2/tde_controller: control loop/level" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="saturated fraction of the steps">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/diagnostics/joint1,joint2/tde_controller: control loop/saturated_fraction" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="rejected joint states, timeouts">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0.000000" right="1.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/diagnostics/joint1,joint2/tde_controller: control loop/rejected_messages" color="#ff7f0e"/>
       <curve name="/diagnostics/joint1,joint2/tde_controller: control loop/timeouts" color="#9467bd"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <customMathEquations/>
 <snippets/>
</root>
