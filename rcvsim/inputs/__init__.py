"""Scenario files read and checked: the scenario, the table of input bounds, the controller
deadline and the identified vehicle-model file. Builds on util, paths, road, opendrive, estimation."""
