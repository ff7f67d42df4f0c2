<?xml version="1.0"?>
<!-- An empty CF standard name table for the CF checker, which otherwise downloads the real one:
     grainlab's files give no standard_name, so none is looked up (tests/cf.py). -->
<standard_name_table>
  <version_number>0</version_number>
  <last_modified>none: grainlab's files give no standard_name</last_modified>
</standard_name_table>
