"""Model-free TDE-based adaptive robust joint controller for ROS 2 Jazzy."""

__version__ = '0.1.0'

#: Modules whose import adds sections to the parameter table (``register_section``): the
#: nodes' own sections.  The core's table reads this list when it is first used, so it
#: learns them from the package that composes the layers, never by importing a layer above.
TABLE_SECTIONS = ('tdectl_ros.ros.sections',)
