<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scara_task</name>
  <version>0.1.0</version>
  <description>The injection task of the two-joint SCARA: joint names, limits, kinematics, reference motions and the needle-tip error (pure Python; neither ROS nor the simulator).</description>
  <maintainer email="maintainers@aimole-project.org">AI-MOLE maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
