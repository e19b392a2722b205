"""The simulated world of the experiment (paper section III): the table, the tasks, the demonstrator's hand, the robot.

* :mod:`~imitlang.world.scenario`: a task set as a validated file, and the built-in ``paper2010``;
* :mod:`~imitlang.world.random_scenario`: random task sets;
* :mod:`~imitlang.world.shapes`: the shapes a task traces, and how far a path has gone along one;
* :mod:`~imitlang.world.hand_paths`: the simulated demonstrator's hand, drawing like a person with a mouse;
* :mod:`~imitlang.world.vocabulary`: the words a random task set's triggers are drawn from;
* :mod:`~imitlang.world.simulated_robot`, :mod:`~imitlang.world.control`: the robot's hand and the
  closed loop of a reproduction;
* :mod:`~imitlang.world.ideal_shape`: the shape a scene's task should trace, and when its episode ends.
"""
