<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta>
    <task>
      <id>12</id>
      <name>A-W4</name>
      <size>2</size>
      <mode>annotation</mode>
      <overlap>0</overlap>
      <created>2024-05-02 09:12:44.193052+00:00</created>
      <labels>
        <label>
          <name>sugar_beet</name>
          <color>#33ddff</color>
          <type>points</type>
          <attributes>
            <attribute>
              <name>uncertain</name>
              <mutable>False</mutable>
              <input_type>checkbox</input_type>
              <default_value>false</default_value>
              <values>false
true</values>
            </attribute>
          </attributes>
        </label>
        <label>
          <name>grass_weed</name>
          <color>#fa3253</color>
          <type>polygon</type>
          <attributes>
          </attributes>
        </label>
      </labels>
    </task>
    <dumped>2024-05-02 10:01:13.551723+00:00</dumped>
  </meta>
  <image id="0" name="0001.png" width="1296" height="966">
    <points label="sugar_beet" source="manual" occluded="0" points="10.50,12.50" z_order="0">
      <attribute name="uncertain">false</attribute>
    </points>
  </image>
  <image id="1" name="0002.png" width="64" height="48">
  </image>
</annotations>
