"""ASAM OpenDRIVE roads: plan view, elevation, superelevation and lanes of .xodr files.

parse (XML -> records), geometry (plan-view records in closed form), profiles (cubic records),
lanes (lane centres and road edges), chain (roads followed through their links), lane_path
(the driven lane centre as a rcvsim Path), surface (the road surface as a RoadSurface).
"""

from rcvsim.opendrive.chain import Chain, ChainError
from rcvsim.opendrive.lane_path import OpenDriveImport, load_opendrive_path
from rcvsim.opendrive.parse import OpenDriveError, read_opendrive
from rcvsim.opendrive.surface import OpenDriveSurface

__all__ = ["Chain", "ChainError", "OpenDriveError", "OpenDriveImport", "OpenDriveSurface",
           "load_opendrive_path", "read_opendrive"]
