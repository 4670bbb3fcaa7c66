#!/bin/sh
# Creates a throw-away DDS Security PKI for tests in DIR (nothing here is ever committed):
#   identity_ca.pem            identity CA (signs daemon and operator)
#   permissions_ca.pem         permissions CA (signs governance and permissions documents)
#   rogue_ca.pem               a DIFFERENT CA: signs the intruder's identity and its permissions
#   {daemon,operator,intruder}.pem / _key.pem   identity certificates and private keys
#   governance.p7s             join access control on, discovery/liveliness/data ENCRYPT, every topic
#   permissions.p7s            daemon: everything; operator: subscribe imu + attitude + command
#                              reply, publish command (signed by permissions_ca)
#   intruder_permissions.p7s   everything for the intruder, but signed by rogue_ca
#   intruder_governance.p7s    the same governance, signed by rogue_ca (its own world)
# Usage: make_test_pki.sh DIR [TOPIC_PREFIX]   (TOPIC_PREFIX default "rt/")
set -euf  # -f: topic patterns like * are not file globs
dir=$1
prefix=${2:-rt/}
mkdir -p "$dir"
cd "$dir"
umask 077

ec_key() { openssl ecparam -name prime256v1 -genkey -noout -out "$1" 2>/dev/null; }

ca() {  # name subject
  ec_key "$1_key.pem"
  openssl req -x509 -new -key "$1_key.pem" -sha256 -days 3650 -subj "$2" -out "$1.pem" \
    -addext "basicConstraints=critical,CA:TRUE" 2>/dev/null
}

leaf() {  # name subject ca
  ec_key "$1_key.pem"
  openssl req -new -key "$1_key.pem" -subj "$2" -out "$1.csr" 2>/dev/null
  printf 'basicConstraints=CA:FALSE\n' >"$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$3.pem" -CAkey "$3_key.pem" -CAcreateserial -sha256 -days 3650 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

sign() {  # in out ca
  openssl smime -sign -in "$1" -text -out "$2" -signer "$3.pem" -inkey "$3_key.pem" 2>/dev/null
}

ca identity_ca "/C=NL/O=imu-fusiond test/CN=Identity CA"
ca permissions_ca "/C=NL/O=imu-fusiond test/CN=Permissions CA"
ca rogue_ca "/C=NL/O=imu-fusiond test/CN=Identity CA"  # same name, different key: not trusted
leaf daemon "/C=NL/O=imu-fusiond test/CN=daemon" identity_ca
leaf operator "/C=NL/O=imu-fusiond test/CN=operator" identity_ca
leaf intruder "/C=NL/O=imu-fusiond test/CN=operator" rogue_ca  # claims to be the operator

cat >governance.xml <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF

grant() {  # name subject publish-topics subscribe-topics
  printf '    <grant name="%s">\n      <subject_name>%s</subject_name>\n' "$1" "$2"
  printf '      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2100-01-01T00:00:00</not_after></validity>\n'
  printf '      <allow_rule>\n        <domains><id_range><min>0</min><max>230</max></id_range></domains>\n'
  printf '        <publish><topics>'
  for t in $3; do printf '<topic>%s</topic>' "$t"; done
  printf '</topics></publish>\n        <subscribe><topics>'
  for t in $4; do printf '<topic>%s</topic>' "$t"; done
  printf '</topics></subscribe>\n      </allow_rule>\n      <default>DENY</default>\n    </grant>\n'
}

permissions() {  # grants...
  printf '<?xml version="1.0" encoding="UTF-8"?>\n'
  printf '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">\n'
  printf '  <permissions>\n%s\n  </permissions>\n</dds>\n' "$1"
}

p=$prefix
permissions "$(grant daemon "C=NL,O=imu-fusiond test,CN=daemon" '*' '*')
$(grant operator "C=NL,O=imu-fusiond test,CN=operator" "${p}imu_fusion/command" \
  "${p}imu/data ${p}imu_fusion/attitude ${p}imu_fusion/command_reply")" >permissions.xml
permissions "$(grant intruder "C=NL,O=imu-fusiond test,CN=operator" '*' '*')" >intruder_permissions.xml

sign governance.xml governance.p7s permissions_ca
sign permissions.xml permissions.p7s permissions_ca
sign governance.xml intruder_governance.p7s rogue_ca
sign intruder_permissions.xml intruder_permissions.p7s rogue_ca
