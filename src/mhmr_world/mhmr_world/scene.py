"""The world's scene in standard messages, for RViz2 and Foxglove (SPEC section 10).

- ``/map``: ``nav_msgs/OccupancyGrid`` of the obstacle grid, frame ``map``,
  one cell per ``world.grid_resolution_m`` (100 = obstacle, 0 = free), origin
  at the map's lower-left corner: row r, column c is the square
  [c, c+1) x [r, r+1) times the resolution, as ``core.terrain`` has it;
- ``/world/poi_markers``: ``visualization_msgs/MarkerArray``, per POI a
  cylinder (colour by attribute, width by complexity, grey once done) and a
  label; the first array of each episode starts with a DELETEALL, so the last
  episode's POIs go;
- ``/tf``: ``tf2_msgs/TFMessage`` with ``map -> <agent>`` per step (UAVs at
  ``UAV_ALTITUDE_M``, as in the live view).

Message building only: the world node decides when these go out.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from mhmr_common import names
from mhmr_common.protocol import ATTRIBUTES

OCCUPIED, FREE = 100, 0
#: the colours of the live view (mhmr_bringup.foxglove_view), so both look alike
ATTRIBUTE_RGBA = {"survivor": (0.80, 0.47, 0.65, 0.9), "hazard": (0.84, 0.37, 0.00, 0.9),
                  "resource": (0.34, 0.71, 0.91, 0.9)}
DONE_RGBA = (0.6, 0.6, 0.6, 0.5)
UAV_ALTITUDE_M = 3.0
POI_HEIGHT_M = 0.5


def occupancy_grid(obstacles: np.ndarray, resolution: float, stamp) -> OccupancyGrid:
    """``obstacles[row=y, col=x]`` (True = blocked) as an OccupancyGrid: its
    data is row-major from (0, 0), which is the grid's own order."""
    rows, cols = obstacles.shape
    msg = OccupancyGrid()
    msg.header.stamp = stamp
    msg.header.frame_id = names.MAP_FRAME
    msg.info.map_load_time = stamp
    msg.info.resolution = float(resolution)
    msg.info.width, msg.info.height = int(cols), int(rows)
    msg.info.origin.orientation.w = 1.0
    msg.data = np.where(obstacles, OCCUPIED, FREE).astype(np.int8).ravel().tolist()
    return msg


def _rgba(values) -> ColorRGBA:
    r, g, b, a = values
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def poi_markers(pois, stamp, first_of_episode: bool) -> MarkerArray:
    """Every POI of the episode (``protocol.Poi`` records) as markers."""
    out = MarkerArray()
    if first_of_episode:
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = names.MAP_FRAME
        clear.header.stamp = stamp
        out.markers.append(clear)
    for poi in pois:
        attribute = ATTRIBUTES[poi.attribute]
        colour = _rgba(DONE_RGBA if poi.done else ATTRIBUTE_RGBA[attribute])
        body = Marker(ns="pois", id=int(poi.id), type=Marker.CYLINDER, action=Marker.ADD, color=colour)
        width = 0.8 + 0.4 * poi.complexity
        body.scale.x = body.scale.y = width
        body.scale.z = POI_HEIGHT_M
        body.pose.position.x, body.pose.position.y, body.pose.position.z = poi.x, poi.y, POI_HEIGHT_M / 2
        body.pose.orientation.w = 1.0
        label = Marker(ns="poi_labels", id=int(poi.id), type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                       color=_rgba((1.0, 1.0, 1.0, 1.0)),
                       text=f"POI {poi.id} {attribute} c{poi.complexity}" + (" done" if poi.done else ""))
        label.scale.z = 1.0
        label.pose.position.x, label.pose.position.y, label.pose.position.z = poi.x, poi.y, POI_HEIGHT_M + 1.0
        label.pose.orientation.w = 1.0
        for marker in (body, label):
            marker.header.frame_id = names.MAP_FRAME
            marker.header.stamp = stamp
            out.markers.append(marker)
    return out


def agent_transforms(specs, positions: np.ndarray, stamp) -> TFMessage:
    """``map -> <agent name>`` for every agent at ``positions[index]``."""
    out = TFMessage()
    for spec in specs:
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id = names.MAP_FRAME
        t.child_frame_id = spec.name
        t.transform.translation.x = float(positions[spec.index, 0])
        t.transform.translation.y = float(positions[spec.index, 1])
        t.transform.translation.z = UAV_ALTITUDE_M if spec.kind == "uav" else 0.0
        t.transform.rotation.w = 1.0
        out.transforms.append(t)
    return out
